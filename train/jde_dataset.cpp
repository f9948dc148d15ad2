#include "train/jde_dataset.h"

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <stdexcept>

#include "core/io/image_header.h"
#include "core/io/json.h"
#include "core/io/text.h"

namespace depthmot::train {

namespace fs = std::filesystem;

namespace {

std::string read_text(const std::string& path, const char* what) {
  std::ifstream f(path, std::ios::binary);
  if (!f) throw std::runtime_error(path + ": missing " + what);
  std::ostringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

// "path:line:column" of a byte offset of `text` (1-based).
std::string text_position(const std::string& path, const std::string& text, size_t offset) {
  const auto [line, column] = core::io::json_line_column(text, offset);
  return path + ":" + std::to_string(line) + ":" + std::to_string(column);
}

// ---------------------------------------------------------------------------------------------------
// Labels and images

struct Report {
  const JdeOptions& options;
  LoadReport& report;
  void add(const std::string& message, int64_t LoadReport::*counter) {
    if (!options.skip_bad) throw std::runtime_error(message);
    ++(report.*counter);
    if (report.messages.size() < options.max_messages) report.messages.push_back(message);
  }
};

bool parse_double(const std::string& token, double* out) {
  double v = 0;
  if (!core::io::parse_decimal(token, v)) return false;
  *out = v;
  return true;
}

// Reads one label file into pixel boxes; a missing file is an image without objects.
std::vector<Annotation> read_labels(const std::string& path, ImageSize size, Report& rep) {
  std::vector<Annotation> boxes;
  std::ifstream f(path);
  if (!f) return boxes;
  std::string line;
  int64_t lineno = 0;
  while (std::getline(f, line)) {
    if (++lineno == 1) core::io::strip_utf8_bom(line);
    std::istringstream ss(line);
    std::vector<std::string> tok;
    for (std::string t; ss >> t;) tok.push_back(t);
    if (tok.empty()) continue;
    const std::string where = path + ":" + std::to_string(lineno) + ": ";
    if (tok.size() != 6) {
      rep.add(where + "expected 6 fields 'class id cx cy w h', got " + std::to_string(tok.size()),
              &LoadReport::skipped_rows);
      continue;
    }
    double v[6];
    int bad = -1;
    for (int i = 0; i < 6 && bad < 0; ++i)
      if (!parse_double(tok[static_cast<size_t>(i)], &v[i]) || !std::isfinite(v[i])) bad = i;
    std::string reason;
    if (bad >= 0) {
      reason = "expected a number, got '" + tok[static_cast<size_t>(bad)] + "'";
    } else if (v[0] != std::floor(v[0]) || v[0] < 0 || v[0] > 1e6) {
      reason = "expected a non-negative integer class, got '" + tok[0] + "'";
    } else if (v[1] != std::floor(v[1]) || v[1] < -1 || v[1] > 9e15) {
      reason = "expected an integer id >= -1, got '" + tok[1] + "'";
    } else if (v[4] < 0 || v[5] < 0) {
      reason = "expected w, h >= 0, got " + tok[4] + " " + tok[5];
    }
    if (!reason.empty()) {
      rep.add(where + reason, &LoadReport::skipped_rows);
      continue;
    }
    Annotation a;
    a.cls = static_cast<int>(v[0]);
    a.id = static_cast<int64_t>(v[1]);
    a.x = static_cast<float>((v[2] - v[4] / 2) * size.width);
    a.y = static_cast<float>((v[3] - v[5] / 2) * size.height);
    a.w = static_cast<float>(v[4] * size.width);
    a.h = static_cast<float>(v[5] * size.height);
    boxes.push_back(a);
  }
  return boxes;
}

// The last run of digits of the file name without extension, or -1.
int64_t file_number(const fs::path& p) {
  const std::string stem = p.stem().string();
  size_t end = stem.size();
  while (end > 0 && !std::isdigit(static_cast<unsigned char>(stem[end - 1]))) --end;
  size_t begin = end;
  while (begin > 0 && std::isdigit(static_cast<unsigned char>(stem[begin - 1]))) --begin;
  if (begin == end || end - begin > 9) return -1;
  return std::stoll(stem.substr(begin, end - begin));
}

std::vector<std::string> read_list(const std::string& path) {
  std::istringstream ss(read_text(path, "image list file"));
  std::vector<std::string> out;
  for (std::string line; std::getline(ss, line);) {
    const size_t b = line.find_first_not_of(" \t\r\n");
    if (b == std::string::npos) continue;
    const size_t e = line.find_last_not_of(" \t\r\n");
    out.push_back(line.substr(b, e - b + 1));
  }
  return out;
}

// Groups images into sequences (see the header) and fills the index.
class IndexBuilder {
 public:
  explicit IndexBuilder(const JdeOptions& options) : options_(options) { index_.layout = "jde"; }

  void add_list(const std::string& list_path, const std::string& root) {
    Report rep{options_, index_.report};
    for (const std::string& line : read_list(list_path)) {
      const fs::path image = (fs::path(root) / line).lexically_normal();
      const std::string image_str = image.string();
      if (!fs::is_regular_file(image)) {
        rep.add(image_str + ": missing image (listed in " + list_path + ")", &LoadReport::skipped_frames);
        continue;
      }
      ImageSize size;
      try {
        size = image_size(image_str);
      } catch (const std::runtime_error& e) {
        rep.add(e.what(), &LoadReport::skipped_frames);
        continue;
      }
      FrameRecord fr;
      fr.image = image_str;
      fr.frame = static_cast<int>(file_number(image));
      fr.boxes = read_labels(jde_label_path(image_str), size, rep);
      const std::string dir = image.parent_path().string();
      auto it = seq_of_dir_.find(dir);
      if (it == seq_of_dir_.end()) {
        it = seq_of_dir_.emplace(dir, index_.sequences.size()).first;
        SequenceRecord s;
        s.name = image.parent_path().filename().string();
        s.dir = dir;
        index_.sequences.push_back(std::move(s));
        sizes_.emplace_back();
      }
      index_.sequences[it->second].frames.push_back(std::move(fr));
      sizes_[it->second].push_back(size);
    }
  }

  DatasetIndex finish() {
    for (size_t s = 0; s < index_.sequences.size(); ++s) {
      SequenceRecord& seq = index_.sequences[s];
      std::vector<FrameRecord>& frames = seq.frames;
      std::vector<int> numbers;
      for (const FrameRecord& f : frames) numbers.push_back(f.frame);
      std::vector<int> sorted = numbers;
      std::sort(sorted.begin(), sorted.end());
      const bool numbered =
          sorted.front() >= 0 && std::adjacent_find(sorted.begin(), sorted.end()) == sorted.end();
      if (numbered) {
        std::stable_sort(frames.begin(), frames.end(),
                         [](const FrameRecord& a, const FrameRecord& b) { return a.frame < b.frame; });
      } else {
        for (size_t i = 0; i < frames.size(); ++i) frames[i].frame = static_cast<int>(i + 1);
      }
      const std::vector<ImageSize>& sz = sizes_[s];
      const bool same = std::all_of(sz.begin(), sz.end(), [&](const ImageSize& a) {
        return a.width == sz[0].width && a.height == sz[0].height;
      });
      if (same) {
        seq.width = sz[0].width;
        seq.height = sz[0].height;
      }
    }
    return std::move(index_);
  }

 private:
  const JdeOptions& options_;
  DatasetIndex index_;
  std::map<std::string, size_t> seq_of_dir_;
  std::vector<std::vector<ImageSize>> sizes_;
};

}  // namespace

// -----------------------------------------------------------------------------------------------------

ImageSize image_size(const std::string& path) {
  ImageSize s;
  if (read_image_header(path, &s)) return s;
  if (!fs::is_regular_file(path)) throw std::runtime_error(path + ": missing image");
  core::io::check_image_size(path);  // throws for every file whose header gave no size
  throw std::runtime_error(path + ": unreadable image");
}

std::string jde_label_path(const std::string& image_path) {
  const fs::path p(image_path);
  int last = -1, i = 0;
  for (const fs::path& c : p.parent_path()) {
    if (c == "images") last = i;
    ++i;
  }
  if (last < 0)
    throw std::runtime_error(image_path + ": no 'images' folder in the path to derive the label file from");
  fs::path out;
  i = 0;
  for (const fs::path& c : p.parent_path()) out /= (i++ == last ? fs::path("labels_with_ids") : c);
  out /= p.filename();
  out.replace_extension(".txt");
  return out.string();
}

JdeConfig read_jde_config(const std::string& json_path) {
  using core::io::JsonValue;
  const std::string text = read_text(json_path, "data config file");
  auto fail_at = [&](size_t offset, const std::string& reason) {
    throw std::runtime_error(text_position(json_path, text, offset) + ": " + reason);
  };
  JsonValue doc;
  try {
    doc = core::io::parse_json(text);
  } catch (const core::io::JsonError& e) {
    fail_at(e.offset(), e.what());
  }
  if (doc.kind != JsonValue::Kind::Object) fail_at(doc.offset, "expected a JSON object at the top level");
  JdeConfig cfg;
  bool has_root = false;
  for (const auto& [key, value] : doc.members) {
    if (key == "root") {
      if (value.kind != JsonValue::Kind::String)
        fail_at(value.offset, std::string("\"root\": expected a string, got ") + json_kind_name(value.kind));
      cfg.root = value.text;
      has_root = true;
    } else if (value.kind == JsonValue::Kind::Object) {
      std::vector<std::pair<std::string, std::string>> lists;
      for (const auto& [name, path] : value.members) {
        if (path.kind != JsonValue::Kind::String)
          fail_at(path.offset, std::string("\"") + key + "\".\"" + name +
                                   "\": expected a list file path string, got " + json_kind_name(path.kind));
        lists.emplace_back(name, path.text);
      }
      cfg.splits.emplace_back(key, std::move(lists));
    }
  }
  if (!has_root) throw std::runtime_error(json_path + ": no \"root\" key");
  return cfg;
}

DatasetIndex read_jde(const std::string& json_path, const std::string& base_dir, const JdeOptions& options) {
  const JdeConfig cfg = read_jde_config(json_path);
  const fs::path base = base_dir.empty() ? fs::path(json_path).parent_path() : fs::path(base_dir);
  const auto split = std::find_if(cfg.splits.begin(), cfg.splits.end(),
                                  [&](const auto& s) { return s.first == options.split; });
  if (split == cfg.splits.end()) {
    std::string keys;
    for (const auto& s : cfg.splits) {
      if (!keys.empty()) keys += ", ";
      keys += s.first;
    }
    throw std::runtime_error(json_path + ": no split \"" + options.split + "\" (has: " + keys + ")");
  }
  const std::string root = (base / cfg.root).lexically_normal().string();
  IndexBuilder builder(options);
  for (const auto& [name, list] : split->second)
    builder.add_list((base / list).lexically_normal().string(), root);
  return builder.finish();
}

DatasetIndex read_jde_list(const std::string& list_path, const std::string& root, const JdeOptions& options) {
  IndexBuilder builder(options);
  builder.add_list(list_path, root);
  return builder.finish();
}

}  // namespace depthmot::train
