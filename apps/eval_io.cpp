#include "apps/eval_io.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <sstream>
#include <stdexcept>
#include <unordered_map>

#include "apps/track_io.h"
#include "tracker/eval/metrics.h"

namespace depthmot::apps {

namespace {

std::string at_line(const std::string& path, int line) {
  return path + ":" + std::to_string(line) + ": ";
}

std::string strip(const std::string& s) {
  size_t b = s.find_first_not_of(" \t\r");
  if (b == std::string::npos) return "";
  size_t e = s.find_last_not_of(" \t\r");
  return s.substr(b, e - b + 1);
}

// Python float(): optional sign, decimal / exponent notation, inf, nan.
bool parse_number(const std::string& s, double& out) {
  if (s.empty()) return false;
  const char* b = s.data();
  const char* e = s.data() + s.size();
  if (*b == '+') ++b;
  if (b == e || *b == '+') return false;
  auto [p, ec] = std::from_chars(b, e, out);
  return ec == std::errc() && p == e;
}

std::vector<std::string> split_fields(const std::string& line, bool comma) {
  std::vector<std::string> out;
  if (comma) {
    size_t start = 0;
    while (true) {
      size_t c = line.find(',', start);
      out.push_back(strip(line.substr(start, c == std::string::npos ? std::string::npos : c - start)));
      if (c == std::string::npos) break;
      start = c + 1;
    }
    if (out.size() > 1 && out.back().empty()) out.pop_back();
  } else {
    std::istringstream ss(line);
    std::string f;
    while (ss >> f) out.push_back(f);
  }
  return out;
}

long long py_int(double v) {
  return static_cast<long long>(std::trunc(v));
}

}  // namespace

long long EvalRow::col_int(int col, long long fallback) const {
  if (col < 7 || col > 10)
    throw std::invalid_argument("[EvalRow::col_int] expected col in 7..10, got " + std::to_string(col));
  const double v = tail[size_t(col - 7)];
  if (!has(col) || !std::isfinite(v) || std::abs(v) >= 9.2e18) return fallback;
  return py_int(v);
}

EvalFile read_eval_file(const std::string& path, int min_columns, const std::string& layout) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error(path + ": cannot open file");
  EvalFile file;
  file.path = path;
  std::unordered_map<int, std::pair<int, int>> frame_cols;  // frame -> (columns, first line)
  std::string raw;
  int delimiter = -1;  // -1 undecided, 1 comma, 0 whitespace
  for (int line_no = 1; std::getline(in, raw); ++line_no) {
    const std::string line = strip(raw);
    if (line.empty()) continue;
    if (delimiter < 0) delimiter = line.find(',') != std::string::npos ? 1 : 0;
    const std::vector<std::string> fields = split_fields(line, delimiter == 1);
    const int n = int(fields.size());
    if (n < min_columns)
      throw std::runtime_error(at_line(path, line_no) + "expected at least " + std::to_string(min_columns) +
                               " columns (" + layout + "), got " + std::to_string(n));
    double v[10] = {};
    for (int c = 0; c < n; ++c) {
      double x = 0;
      if (fields[size_t(c)].empty())
        throw std::runtime_error(at_line(path, line_no) + "malformed row: empty field in column " +
                                 std::to_string(c + 1));
      if (!parse_number(fields[size_t(c)], x))
        throw std::runtime_error(at_line(path, line_no) + "malformed row: column " + std::to_string(c + 1) +
                                 " is not a number ('" + fields[size_t(c)] + "')");
      if (c < 8 && !std::isfinite(x))
        throw std::runtime_error(at_line(path, line_no) + "malformed row: column " + std::to_string(c + 1) +
                                 " is not finite ('" + fields[size_t(c)] + "')");
      if (c < 10) v[c] = x;
    }
    if (std::abs(v[0]) > double(kMaxEvalFrame) || std::abs(v[1]) >= 9.2e18)
      throw std::runtime_error(at_line(path, line_no) +
                               "malformed row: frame or id out of range (frames up to " +
                               std::to_string(kMaxEvalFrame) + ")");
    EvalRow r;
    r.frame = int(py_int(v[0]));
    r.id = py_int(v[1]);
    r.x = v[2];
    r.y = v[3];
    r.w = v[4];
    r.h = v[5];
    for (int c = 6; c < std::min(n, 10); ++c) r.tail[size_t(c - 6)] = v[c];
    r.num_cols = n;
    r.line = line_no;
    auto [it, fresh] = frame_cols.try_emplace(r.frame, n, line_no);
    if (!fresh && it->second.first != n)
      throw std::runtime_error(
          at_line(path, line_no) + "malformed row: " + std::to_string(n) + " columns, but line " +
          std::to_string(it->second.second) + " of the same frame " + std::to_string(r.frame) + " has " +
          std::to_string(it->second.first) + " (TrackEval reads a frame as one numeric array)");
    file.max_frame = std::max(file.max_frame, r.frame);
    file.rows.push_back(r);
  }
  if (in.bad()) throw std::runtime_error(path + ": read error");
  return file;
}

void check_unique_ids(const EvalFile& file) {
  std::map<std::pair<int, long long>, int> seen;  // (frame, id) -> first line
  for (const EvalRow& r : file.rows) {
    auto [it, fresh] = seen.try_emplace({r.frame, r.id}, r.line);
    if (!fresh)
      throw std::runtime_error(at_line(file.path, r.line) + "id " + std::to_string(r.id) +
                               " appears twice in frame " + std::to_string(r.frame) + " (first at line " +
                               std::to_string(it->second) + ")");
  }
}

EvalFile read_mot_gt(const std::string& path) {
  EvalFile f = read_eval_file(path, 8, "frame,id,x,y,w,h,conf,class[,vis]");
  check_unique_ids(f);
  return f;
}

EvalFile read_results(const std::string& path, bool check_class, bool check_duplicates) {
  EvalFile f = read_eval_file(path, 7, "frame,id,x,y,w,h,conf[,...]");
  if (check_class)
    for (const EvalRow& r : f.rows)
      if (r.has(8) && r.col_int(8) > 1)
        throw std::runtime_error(
            at_line(path, r.line) + "class column (8) is " + std::to_string(r.col_int(8)) +
            ", TrackEval's MOTChallenge evaluation accepts only values <= 1 (pedestrian); "
            "write -1 there or use --protocol visdrone");
  if (check_duplicates) check_unique_ids(f);
  return f;
}

void check_frame_range(const EvalFile& file, int seq_length) {
  for (const EvalRow& r : file.rows)
    if (r.frame < 1 || r.frame > seq_length)
      throw std::runtime_error(at_line(file.path, r.line) + "frame " + std::to_string(r.frame) +
                               " is outside 1.." + std::to_string(seq_length) + " (sequence length " +
                               std::to_string(seq_length) + ")");
}

int resolve_seq_length(int explicit_length, const std::string& seqinfo_path, const EvalFile& gt,
                       const EvalFile& res, std::string* source) {
  auto set = [&](const char* s) {
    if (source) *source = s;
  };
  if (explicit_length > 0) {
    set("--seq-length");
    return explicit_length;
  }
  if (!seqinfo_path.empty()) {
    const SequenceInfo info = read_seqinfo(seqinfo_path);
    if (info.seq_length <= 0) throw std::runtime_error(seqinfo_path + ": no seqLength");
    set("seqinfo.ini");
    return info.seq_length;
  }
  set("last frame");
  return std::max(gt.max_frame, res.max_frame);
}

std::vector<std::vector<EvalRow>> group_by_frame(const EvalFile& file, int seq_length) {
  check_frame_range(file, seq_length);
  std::vector<std::vector<EvalRow>> out(size_t(std::max(seq_length, 0)));
  for (const EvalRow& r : file.rows) out[size_t(r.frame - 1)].push_back(r);
  return out;
}

tracker::eval::SequenceData build_sequence_data(const EvalSequence& seq) {
  if (seq.seq_length < 0 || seq.gt.size() != size_t(seq.seq_length) ||
      seq.res.size() != size_t(seq.seq_length))
    throw std::invalid_argument(
        "[build_sequence_data] expected gt and res with seq_length = " + std::to_string(seq.seq_length) +
        " frames, got " + std::to_string(seq.gt.size()) + " and " + std::to_string(seq.res.size()));
  // Relabel ids in ascending order of the file ids, as TrackEval's np.unique + id map does.
  auto relabel = [&](const std::vector<std::vector<EvalRow>>& frames, const std::string& path) {
    std::map<long long, int> ids;
    for (const auto& rows : frames) {
      std::map<long long, int> in_frame;
      for (const EvalRow& r : rows) {
        if (r.id < 0)
          throw std::runtime_error(at_line(path, r.line) + "negative id " + std::to_string(r.id) +
                                   " (TrackEval's id relabelling does not support negative ids)");
        auto [it, fresh] = in_frame.try_emplace(r.id, r.line);
        if (!fresh)
          throw std::runtime_error(at_line(path, r.line) + "id " + std::to_string(r.id) +
                                   " appears twice in frame " + std::to_string(r.frame) + " (first at line " +
                                   std::to_string(it->second) + ")");
        ids.emplace(r.id, 0);
      }
    }
    int next = 0;
    for (auto& kv : ids) kv.second = next++;
    return ids;
  };
  const auto gt_map = relabel(seq.gt, seq.gt_path);
  const auto res_map = relabel(seq.res, seq.res_path);

  tracker::eval::SequenceData d;
  d.num_timesteps = seq.seq_length;
  d.num_gt_ids = int(gt_map.size());
  d.num_tracker_ids = int(res_map.size());
  d.gt_ids.resize(size_t(seq.seq_length));
  d.tracker_ids.resize(size_t(seq.seq_length));
  d.similarity.resize(size_t(seq.seq_length));
  std::vector<Eigen::Vector4d> gb, tb;
  for (size_t t = 0; t < size_t(seq.seq_length); ++t) {
    gb.clear();
    tb.clear();
    for (const EvalRow& r : seq.gt[t]) {
      d.gt_ids[t].push_back(gt_map.at(r.id));
      gb.emplace_back(r.x, r.y, r.w, r.h);
    }
    for (const EvalRow& r : seq.res[t]) {
      d.tracker_ids[t].push_back(res_map.at(r.id));
      tb.emplace_back(r.x, r.y, r.w, r.h);
    }
    d.num_gt_dets += (long long)gb.size();
    d.num_tracker_dets += (long long)tb.size();
    d.similarity[t] = tracker::eval::box_iou_matrix(gb, tb);
  }
  return d;
}

// ---------------------------------------------------------------------------------------------------------
// Reports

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

std::string json_string(const std::string& s) {
  return "\"" + json_escape(s) + "\"";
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

}  // namespace depthmot::apps
