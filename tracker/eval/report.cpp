#include "tracker/eval/report.h"

#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

namespace depthmot::tracker::eval {

const std::vector<std::string>& report_fields() {
  static const std::vector<std::string> k = {"HOTA", "DetA", "AssA", "DetRe", "DetPr",  "AssRe",  "AssPr",
                                             "LocA", "MOTA", "MOTP", "MODA",  "CLR_TP", "CLR_FN", "CLR_FP",
                                             "IDSW", "MT",   "PT",   "ML",    "Frag",   "IDF1",   "IDR",
                                             "IDP",  "IDTP", "IDFN", "IDFP"};
  return k;
}

bool is_count_field(const std::string& name) {
  static const char* k[] = {"CLR_TP", "CLR_FN", "CLR_FP", "IDSW", "MT",  "PT",
                            "ML",     "Frag",   "IDTP",   "IDFN", "IDFP"};
  for (const char* c : k)
    if (name == c) return true;
  return false;
}

namespace {

// One field as JSON / CSV text; `null_text` for a non-finite ratio.
std::string number_text(const std::string& field, double v, const char* null_text) {
  char buf[64];
  if (is_count_field(field)) {
    std::snprintf(buf, sizeof buf, "%lld", std::llround(v));
  } else if (!std::isfinite(v)) {
    return null_text;
  } else {
    std::snprintf(buf, sizeof buf, "%.17g", v);
  }
  return buf;
}

// A JSON string literal. (core/io/json.h has the project's escaper; this library stands on the standard
// library alone.)
std::string json_string(const std::string& s) {
  std::string out = "\"";
  for (const char c : s) {
    if (c == '"' || c == '\\') out += '\\';
    if (static_cast<unsigned char>(c) < 0x20) {
      char buf[8];
      std::snprintf(buf, sizeof buf, "\\u%04x", c);
      out += buf;
    } else {
      out += c;
    }
  }
  return out + "\"";
}

void json_fields(std::string& out, const tracker::eval::MetricsResult& m, const std::string& indent) {
  const auto f = tracker::eval::summary_fields(m);
  out += "{\n";
  const auto& names = report_fields();
  for (size_t i = 0; i < names.size(); ++i) {
    out += indent + "  " + json_string(names[i]) + ": " + number_text(names[i], f.at(names[i]), "null");
    out += i + 1 < names.size() ? ",\n" : "\n";
  }
  out += indent + "}";
}

void json_rows(std::string& out,
               const std::vector<std::pair<std::string, tracker::eval::MetricsResult>>& rows,
               const std::string& indent) {
  out += "{\n";
  for (size_t i = 0; i < rows.size(); ++i) {
    out += indent + "  " + json_string(rows[i].first) + ": ";
    json_fields(out, rows[i].second, indent + "  ");
    out += i + 1 < rows.size() ? ",\n" : "\n";
  }
  out += indent + "}";
}

std::string csv_cell(const std::string& s) {
  if (s.find_first_of(",\"\n") == std::string::npos) return s;
  std::string out = "\"";
  for (char c : s) out += c == '"' ? std::string("\"\"") : std::string(1, c);
  return out + "\"";
}

}  // namespace

std::string format_report_json(const EvalReport& r) {
  std::string out;
  if (r.blocks.size() == 1 && r.class_combined.empty()) {
    json_rows(out, r.blocks[0].rows, "");
    return out + "\n";
  }
  out += "{\n";
  const size_t n = r.blocks.size() + r.class_combined.size();
  size_t k = 0;
  for (const auto& b : r.blocks) {
    out += "  " + json_string(b.cls) + ": ";
    json_rows(out, b.rows, "  ");
    out += ++k < n ? ",\n" : "\n";
  }
  for (const auto& c : r.class_combined) {
    out += "  " + json_string(c.first) + ": ";
    json_rows(out, {{"COMBINED", c.second}}, "  ");
    out += ++k < n ? ",\n" : "\n";
  }
  return out + "}\n";
}

std::string format_report_csv(const EvalReport& r) {
  const bool per_class = !(r.blocks.size() == 1 && r.class_combined.empty());
  const auto& names = report_fields();
  std::string out = per_class ? "class,seq" : "seq";
  for (const auto& n : names) {
    out += ',';
    out += n;
  }
  out += "\n";
  auto row = [&](const std::string& cls, const std::string& seq, const tracker::eval::MetricsResult& m) {
    const auto f = tracker::eval::summary_fields(m);
    if (per_class) out += csv_cell(cls) + ",";
    out += csv_cell(seq);
    for (const auto& n : names) {
      out += ',';
      out += number_text(n, f.at(n), "");
    }
    out += "\n";
  };
  for (const auto& b : r.blocks)
    for (const auto& [seq, m] : b.rows) row(b.cls, seq, m);
  for (const auto& [cls, m] : r.class_combined) row(cls, "COMBINED", m);
  return out;
}

std::string format_report_table(const EvalReport& r) {
  static const std::vector<std::pair<std::string, std::vector<std::string>>> groups = {
      {"HOTA", {"HOTA", "DetA", "AssA", "DetRe", "DetPr", "AssRe", "AssPr", "LocA"}},
      {"CLEAR", {"MOTA", "MOTP", "MODA", "CLR_TP", "CLR_FN", "CLR_FP", "IDSW", "MT", "PT", "ML", "Frag"}},
      {"Identity", {"IDF1", "IDR", "IDP", "IDTP", "IDFN", "IDFP"}}};
  std::vector<EvalReport::Block> blocks = r.blocks;
  if (!r.class_combined.empty()) {
    EvalReport::Block comb{"class combination", {}};
    for (const auto& c : r.class_combined) comb.rows.push_back(c);
    blocks.push_back(comb);
  }
  std::string out;
  char buf[64];
  for (const auto& b : blocks) {
    size_t width = 12;
    for (const auto& row : b.rows) width = std::max(width, row.first.size() + 2);
    for (const auto& [group, fields] : groups) {
      std::string line = group + ": " + b.cls;
      line.resize(std::max(line.size() + 1, width), ' ');
      for (const auto& f : fields) {
        std::snprintf(buf, sizeof buf, "%-10s", f.c_str());
        line += buf;
      }
      out += line + "\n";
      for (const auto& [name, m] : b.rows) {
        const auto vals = tracker::eval::summary_fields(m);
        std::string l = name;
        l.resize(std::max(l.size() + 1, std::max(width, group.size() + b.cls.size() + 3)), ' ');
        for (const auto& f : fields) {
          const double v = vals.at(f);
          if (is_count_field(f))
            std::snprintf(buf, sizeof buf, "%-10lld", std::llround(v));
          else
            std::snprintf(buf, sizeof buf, "%-10.3f", 100 * v);
          l += buf;
        }
        out += l + "\n";
      }
      out += "\n";
    }
  }
  return out;
}

}  // namespace depthmot::tracker::eval
