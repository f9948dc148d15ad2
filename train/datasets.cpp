#include "train/datasets.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/io/media_files.h"
#include "core/io/text.h"
#include "depth/camera_files.h"
#include "train/jde_dataset.h"
#include "train/video_frames.h"

namespace depthmot::train {

namespace fs = std::filesystem;

namespace {

// A recoverable problem: thrown by the parsers, turned into a report entry by skip_bad.
struct BadInput : std::runtime_error {
  using std::runtime_error::runtime_error;
};

std::string where(const std::string& path, int line) {
  return path + ":" + std::to_string(line) + ": ";
}

std::string lower(std::string s) {
  for (char& c : s) c = char(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

std::string trim(const std::string& s) {
  size_t b = 0, e = s.size();
  while (b < e && std::isspace(static_cast<unsigned char>(s[b]))) ++b;
  while (e > b && std::isspace(static_cast<unsigned char>(s[e - 1]))) --e;
  return s.substr(b, e - b);
}

bool is_image_ext(const std::string& ext) {
  const std::string e = lower(ext);
  return e == ".jpg" || e == ".jpeg" || e == ".png" || e == ".bmp";
}

// Collects the report entries of one load.
struct Reporter {
  const DatasetOptions& options;
  LoadReport report;
  void warn(const std::string& message) {
    if (report.messages.size() < options.max_messages) report.messages.push_back(message);
  }
};

// One parsed annotation row: its numeric fields and 1-based line number.
struct Row {
  std::vector<double> v;
  int line = 0;
};

// Reads a comma-separated numeric file; a malformed row throws BadInput (caught per row by the callers'
// skip_bad handling through `bad`).
template <class OnBad>
std::vector<Row> read_rows(const std::string& path, size_t min_columns, OnBad bad) {
  std::ifstream in(path);
  if (!in) throw BadInput(path + ": cannot open annotation file");
  std::vector<Row> rows;
  std::string text;
  int line = 0;
  while (std::getline(in, text)) {
    if (++line == 1) core::io::strip_utf8_bom(text);
    if (!text.empty() && text.back() == '\r') text.pop_back();
    if (trim(text).empty()) continue;
    Row row;
    row.line = line;
    std::vector<std::string> fields;
    size_t start = 0;
    for (;;) {
      const size_t comma = text.find(',', start);
      fields.push_back(
          trim(text.substr(start, comma == std::string::npos ? std::string::npos : comma - start)));
      if (comma == std::string::npos) break;
      start = comma + 1;
    }
    if (fields.size() > 1 && fields.back().empty()) fields.pop_back();  // "...,1,"
    try {
      for (const std::string& f : fields) {
        double x = 0;
        if (!core::io::parse_decimal(f, x) || !std::isfinite(x))
          throw BadInput(where(path, line) + "non-numeric field '" + f + "'");
        // Frames, ids and categories become ints: beyond their range the conversion would be undefined.
        if (std::abs(x) >= 2147483648.0)
          throw BadInput(where(path, line) + "field '" + f + "' out of range (|value| >= 2^31)");
        row.v.push_back(x);
      }
      if (row.v.size() < min_columns)
        throw BadInput(where(path, line) + "expected at least " + std::to_string(min_columns) +
                       " columns, got " + std::to_string(row.v.size()));
      if (row.v[0] < 1) throw BadInput(where(path, line) + "frame " + fields[0] + " < 1");
      if (row.v[4] <= 0 || row.v[5] <= 0)
        throw BadInput(where(path, line) + "non-positive box size " + fields[4] + "x" + fields[5]);
    } catch (const BadInput& e) {
      bad(e.what());
      continue;
    }
    rows.push_back(std::move(row));
  }
  return rows;
}

Annotation box_of(const Row& r) {
  Annotation a;
  a.x = float(r.v[2]);
  a.y = float(r.v[3]);
  a.w = float(r.v[4]);
  a.h = float(r.v[5]);
  a.id = static_cast<int64_t>(r.v[1]);
  return a;
}

// Fills `seq.frames` from the image folder; the caller then adds the annotations with `frame_of`.
struct FrameTable {
  std::map<int, size_t> by_frame;  // frame number -> index into seq.frames
  void build(SequenceRecord& seq, const std::vector<std::pair<int, std::string>>& images) {
    seq.frames.clear();
    for (const auto& [frame, path] : images) {
      by_frame[frame] = seq.frames.size();
      FrameRecord f;
      f.frame = frame;
      f.image = path;
      seq.frames.push_back(std::move(f));
    }
  }
  // The frame of row r, or BadInput when the frame has no image file.
  FrameRecord& frame_of(SequenceRecord& seq, const Row& r, const std::string& path) {
    const int frame = int(r.v[0]);
    auto it = by_frame.find(frame);
    if (it == by_frame.end()) {
      const int last = seq.frames.empty() ? 0 : seq.frames.back().frame;
      throw BadInput(where(path, r.line) + "frame " + std::to_string(frame) +
                     (frame > last ? " is beyond the last image (" + std::to_string(last) + ")"
                                   : std::string(" has no image file")) +
                     " in " + seq.dir);
    }
    return seq.frames[it->second];
  }
};

// Sequence names: `options.sequences` when given, else the sub-folders of `dir` (sorted).
std::vector<std::string> sequence_names(const std::string& dir, const DatasetOptions& options) {
  if (!fs::is_directory(dir)) throw std::runtime_error(dir + ": missing dataset folder");
  if (!options.sequences.empty()) return options.sequences;
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.is_directory()) names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  return names;
}

// Runs `load` for every sequence; with skip_bad a BadInput (missing file, empty sequence) drops the sequence.
template <class Load>
DatasetIndex load_all(const std::string& layout, const std::vector<std::string>& names,
                      const DatasetOptions& options, Load load) {
  Reporter rep{options, {}};
  DatasetIndex index;
  index.layout = layout;
  for (const std::string& name : names) {
    try {
      SequenceRecord seq = load(name, rep);
      if (seq.frames.empty()) throw BadInput(seq.dir + ": sequence '" + name + "' has no image");
      index.sequences.push_back(std::move(seq));
    } catch (const BadInput& e) {
      if (!options.skip_bad) throw std::runtime_error(e.what());
      ++rep.report.skipped_sequences;
      rep.warn(e.what());
    }
  }
  index.report = std::move(rep.report);
  return index;
}

// The per-row error policy: throw, or count and continue.
auto row_policy(Reporter& rep) {
  return [&rep](const std::string& message) {
    if (!rep.options.skip_bad) throw std::runtime_error(message);
    ++rep.report.skipped_rows;
    rep.warn(message);
  };
}

std::vector<std::pair<int, std::string>> images_or_bad(const std::string& dir) {
  if (!fs::is_directory(dir)) throw BadInput(dir + ": missing image folder");
  return list_frame_images(dir);
}

}  // namespace

const std::vector<int>& visdrone_evaluated_classes() {
  static const std::vector<int> classes = {1, 4, 5, 6, 9};
  return classes;
}

std::vector<std::string> uavdt_split(const std::string& name) {
  static const std::vector<std::string> official_train = {
      "M0101", "M0201", "M0202", "M0204", "M0206", "M0207", "M0210", "M0301", "M0401", "M0402",
      "M0501", "M0603", "M0604", "M0605", "M0702", "M0703", "M0704", "M0901", "M0902", "M1002",
      "M1003", "M1005", "M1006", "M1008", "M1102", "M1201", "M1202", "M1304", "M1305", "M1306"};
  static const std::vector<std::string> official_test = {
      "M0203", "M0205", "M0208", "M0209", "M0403", "M0601", "M0602", "M0606", "M0701", "M0801",
      "M0802", "M1001", "M1004", "M1007", "M1009", "M1101", "M1301", "M1302", "M1303", "M1401"};
  static const std::vector<std::string> depthmot_test = {"M0101", "M0202", "M0203", "M0402", "M0601",
                                                         "M0604", "M1002", "M1003", "M1008", "M1202"};
  std::vector<std::string> all = official_train;
  all.insert(all.end(), official_test.begin(), official_test.end());
  std::sort(all.begin(), all.end());
  if (name == "all") return all;
  if (name == "official-train") return official_train;
  if (name == "official-test") return official_test;
  if (name == "depthmot-test") return depthmot_test;
  if (name == "depthmot-train") {
    std::vector<std::string> out;
    for (const auto& s : all)
      if (std::find(depthmot_test.begin(), depthmot_test.end(), s) == depthmot_test.end()) out.push_back(s);
    return out;
  }
  throw std::invalid_argument(
      "[uavdt_split] expected all, official-train, official-test, depthmot-train or depthmot-test, got '" +
      name + "'");
}

std::vector<std::pair<int, std::string>> list_frame_images(const std::string& dir) {
  if (!fs::is_directory(dir)) throw std::runtime_error(dir + ": missing image folder");
  std::map<int, std::string> frames;
  for (const auto& e : fs::directory_iterator(dir)) {
    if (!e.is_regular_file() || !is_image_ext(e.path().extension().string())) continue;
    const std::string stem = e.path().stem().string();
    size_t end = stem.size();
    while (end > 0 && !std::isdigit(static_cast<unsigned char>(stem[end - 1]))) --end;
    size_t begin = end;
    while (begin > 0 && std::isdigit(static_cast<unsigned char>(stem[begin - 1]))) --begin;
    if (begin == end || end - begin > 9) continue;  // no frame number
    const int frame = std::stoi(stem.substr(begin, end - begin));
    auto [it, inserted] = frames.emplace(frame, e.path().string());
    if (!inserted) {
      const std::string a = std::min(it->second, e.path().string()),
                        b = std::max(it->second, e.path().string());
      throw std::runtime_error(dir + ": frame " + std::to_string(frame) + " has two images: " + a + " and " +
                               b);
    }
  }
  return {frames.begin(), frames.end()};
}

namespace {

// Lines of whitespace- or comma-separated numbers: (line number, values), blank lines skipped.
// depthmot-synth's ground truth beside the VisDrone layout, when present: calib/<seq>.txt, depth/<seq>/ and
// poses/<seq>.txt. A malformed file is a bad input of the sequence; a pose of a frame without an image a
// bad row.
template <class OnBad>
void attach_synth_ground_truth(const std::string& root, SequenceRecord& seq, OnBad bad) {
  const fs::path base(root);
  const std::string calib = (base / "calib" / (seq.name + ".txt")).string();
  const std::string poses = (base / "poses" / (seq.name + ".txt")).string();
  std::map<int, depth::PoseRow> pose_rows;
  try {
    if (fs::is_regular_file(calib)) {
      seq.calib = depth::read_calib_file(calib);
      seq.has_calib = true;
    }
    if (fs::is_regular_file(poses)) pose_rows = depth::read_pose_file(poses);
  } catch (const std::runtime_error& e) {
    throw BadInput(e.what());
  }
  std::map<int, FrameRecord*> by_frame;
  for (FrameRecord& f : seq.frames) by_frame[f.frame] = &f;
  const fs::path depth_dir = base / "depth" / seq.name;
  if (fs::is_directory(depth_dir))
    for (const auto& [frame, path] : list_frame_images(depth_dir.string()))
      if (auto it = by_frame.find(frame); it != by_frame.end()) it->second->depth = path;
  for (const auto& [frame, row] : pose_rows) {
    const auto it = by_frame.find(frame);
    if (it == by_frame.end()) {
      bad(where(poses, row.line) + "frame " + std::to_string(frame) + " has no image");
      continue;
    }
    it->second->has_pose = true;
    it->second->pose = row.pose;
  }
}

}  // namespace

DatasetIndex load_visdrone(const std::string& root, const DatasetOptions& options) {
  const std::string seq_root = (fs::path(root) / "sequences").string();
  const std::string ann_root = (fs::path(root) / "annotations").string();
  if (!fs::is_directory(root)) throw std::runtime_error(root + ": missing dataset folder");
  const auto& evaluated = visdrone_evaluated_classes();
  return load_all(
      "visdrone", sequence_names(seq_root, options), options, [&](const std::string& name, Reporter& rep) {
        SequenceRecord seq;
        seq.name = name;
        seq.dir = (fs::path(seq_root) / name).string();
        FrameTable table;
        table.build(seq, images_or_bad(seq.dir));
        const std::string path = (fs::path(ann_root) / (name + ".txt")).string();
        if (!fs::is_regular_file(path)) throw BadInput(path + ": missing annotation file");
        auto bad = row_policy(rep);
        for (const Row& r : read_rows(path, 10, bad)) {
          try {
            FrameRecord& f = table.frame_of(seq, r, path);
            Annotation a = box_of(r);
            a.score = float(r.v[6]);
            a.cls = int(r.v[7]);
            a.truncation = int(r.v[8]);
            a.occlusion = int(r.v[9]);
            if (a.cls < 0 || a.cls > 11)
              throw BadInput(where(path, r.line) + "category " + std::to_string(a.cls) + " outside 0-11");
            if (a.cls == 0 || a.cls == 11 || a.score == 0) {
              f.ignore.push_back(a);
            } else if (!options.visdrone_evaluated_only ||
                       std::find(evaluated.begin(), evaluated.end(), a.cls) != evaluated.end()) {
              f.boxes.push_back(a);
            }
          } catch (const BadInput& e) {
            bad(e.what());
          }
        }
        attach_synth_ground_truth(root, seq, bad);
        return seq;
      });
}

DatasetIndex load_uavdt(const std::string& root, const DatasetOptions& options) {
  if (!fs::is_directory(root)) throw std::runtime_error(root + ": missing dataset folder");
  const std::string img_root = (fs::path(root) / "UAV-benchmark-M").string();
  const std::string gt_dir = options.uavdt_gt_dir.empty()
                                 ? (fs::path(root) / "UAV-benchmark-MOTD_v1.0" / "GT").string()
                                 : options.uavdt_gt_dir;
  if (!fs::is_directory(img_root)) throw std::runtime_error(img_root + ": missing dataset folder");
  if (!fs::is_directory(gt_dir)) throw std::runtime_error(gt_dir + ": missing ground-truth folder");
  const std::vector<std::string> split = uavdt_split(options.uavdt_split);  // validates the name
  std::vector<std::string> names = options.sequences;
  if (names.empty()) names = options.uavdt_split == "all" ? sequence_names(img_root, options) : split;
  return load_all("uavdt", names, options, [&](const std::string& name, Reporter& rep) {
    SequenceRecord seq;
    seq.name = name;
    seq.dir = (fs::path(img_root) / name).string();
    FrameTable table;
    table.build(seq, images_or_bad(seq.dir));
    const std::string path = (fs::path(gt_dir) / (name + "_gt_whole.txt")).string();
    if (!fs::is_regular_file(path)) throw BadInput(path + ": missing annotation file");
    auto bad = row_policy(rep);
    for (const Row& r : read_rows(path, 9, bad)) {
      try {
        Annotation a = box_of(r);
        a.truncation = int(r.v[6]);
        a.occlusion = int(r.v[7]);
        a.cls = int(r.v[8]);
        if (a.cls < 1 || a.cls > 3)
          throw BadInput(where(path, r.line) + "category " + std::to_string(a.cls) + " outside 1-3");
        table.frame_of(seq, r, path).boxes.push_back(a);
      } catch (const BadInput& e) {
        bad(e.what());
      }
    }
    const std::string ignore_path = (fs::path(gt_dir) / (name + "_gt_ignore.txt")).string();
    if (fs::is_regular_file(ignore_path)) {
      for (const Row& r : read_rows(ignore_path, 6, bad)) {
        try {
          Annotation a = box_of(r);
          a.score = 0;
          table.frame_of(seq, r, ignore_path).ignore.push_back(a);
        } catch (const BadInput& e) {
          bad(e.what());
        }
      }
    }
    return seq;
  });
}

namespace {

// The few seqinfo.ini keys the MOT reader needs (tracker/eval/seqinfo.h is in a library `train` does not
// link).
struct SeqInfo {
  std::string name;
  std::string im_dir = "img1";
  double frame_rate = 30;
  int seq_length = 0, width = 0, height = 0;
};

SeqInfo read_seqinfo_ini(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw BadInput(path + ": missing seqinfo.ini");
  SeqInfo info;
  std::string text;
  int line = 0;
  while (std::getline(in, text)) {
    if (++line == 1) core::io::strip_utf8_bom(text);
    const std::string t = trim(text);
    if (t.empty() || t[0] == ';' || t[0] == '#' || t[0] == '[') continue;
    const size_t eq = t.find('=');
    if (eq == std::string::npos) throw BadInput(where(path, line) + "expected key=value, got '" + t + "'");
    const std::string key = lower(trim(t.substr(0, eq))), value = trim(t.substr(eq + 1));
    auto number = [&]() {
      double x = 0;
      if (!core::io::parse_decimal(value, x) || !(x >= 0) || x >= 2147483648.0)
        throw BadInput(where(path, line) + "expected a non-negative number below 2^31 for " + key +
                       ", got '" + value + "'");
      return x;
    };
    if (key == "name") info.name = value;
    if (key == "imdir") info.im_dir = value;
    if (key == "framerate") info.frame_rate = number();
    if (key == "seqlength") info.seq_length = int(number());
    if (key == "imwidth") info.width = int(number());
    if (key == "imheight") info.height = int(number());
  }
  return info;
}

}  // namespace

DatasetIndex load_mot(const std::string& root, const DatasetOptions& options) {
  if (!fs::is_directory(root)) throw std::runtime_error(root + ": missing dataset folder");
  std::vector<std::string> names = options.sequences;
  if (names.empty())
    for (const std::string& s : sequence_names(root, options))
      if (fs::exists(fs::path(root) / s / "seqinfo.ini") || fs::is_directory(fs::path(root) / s / "img1"))
        names.push_back(s);
  return load_all("mot", names, options, [&](const std::string& name, Reporter& rep) {
    const fs::path dir = fs::path(root) / name;
    const SeqInfo info = read_seqinfo_ini((dir / "seqinfo.ini").string());
    SequenceRecord seq;
    seq.name = name;
    seq.dir = (dir / info.im_dir).string();
    if (info.frame_rate > 0) seq.frame_rate = info.frame_rate;
    seq.width = info.width;
    seq.height = info.height;
    FrameTable table;
    if (fs::is_directory(seq.dir) || !fs::exists(dir / "seqinfo.ini")) {
      table.build(seq, images_or_bad(seq.dir));
    } else {
      try {
        seq.dir =
            core::io::find_sequence_video(dir.string(), info.name.empty() ? name : info.name, info.im_dir);
      } catch (const std::runtime_error& e) {
        throw BadInput(e.what());
      }
      if (info.seq_length < 1)
        throw BadInput((dir / "seqinfo.ini").string() +
                       ": seqLength is needed for a sequence given as a video (" + seq.dir + ")");
      std::vector<std::pair<int, std::string>> frames;
      for (int f = 1; f <= info.seq_length; ++f) frames.emplace_back(f, seq.dir);
      table.build(seq, frames);
      for (FrameRecord& f : seq.frames) f.video_frame = f.frame;
    }
    const std::string path = (dir / "gt" / "gt.txt").string();
    if (!fs::is_regular_file(path)) throw BadInput(path + ": missing annotation file");
    auto bad = row_policy(rep);
    for (const Row& r : read_rows(path, 7, bad)) {
      try {
        FrameRecord& f = table.frame_of(seq, r, path);
        Annotation a = box_of(r);
        a.score = float(r.v[6]);
        // MOT15 rows have 10 columns, the last three world coordinates (or -1): no class, no visibility.
        const bool mot15 = r.v.size() == 10;
        a.cls = r.v.size() > 7 && !mot15 ? int(r.v[7]) : 1;
        const bool has_vis = r.v.size() > 8 && !mot15 && r.v[8] >= 0;
        const double vis = has_vis ? r.v[8] : 1.0;
        a.visibility_pct = has_vis ? int(std::lround(vis * 100)) : -1;
        const bool class_ok = options.mot_classes.empty() ||
                              std::find(options.mot_classes.begin(), options.mot_classes.end(), a.cls) !=
                                  options.mot_classes.end();
        if (a.score == 0 || !class_ok || vis < options.mot_min_visibility)
          f.ignore.push_back(a);
        else
          f.boxes.push_back(a);
      } catch (const BadInput& e) {
        bad(e.what());
      }
    }
    return seq;
  });
}

void verify_images(DatasetIndex& index, const DatasetOptions& options) {
  LoadReport& rep = index.report;
  auto warn = [&](const std::string& message) {
    if (rep.messages.size() < options.max_messages) rep.messages.push_back(message);
  };
  std::vector<SequenceRecord> kept;
  for (SequenceRecord& seq : index.sequences) {
    if (!seq.frames.empty() && seq.frames.front().video_frame > 0) {
      // A sequence given as a video: its frames are decoded now, once, into the cache.
      std::vector<int> wanted;
      for (const FrameRecord& f : seq.frames) wanted.push_back(f.video_frame);
      try {
        VideoFrameCache::instance().load(seq.frames.front().image, wanted);
      } catch (const std::runtime_error& e) {
        if (!options.skip_bad) throw;
        ++rep.skipped_sequences;
        warn(e.what());
        continue;
      }
      const cv::Mat first = VideoFrameCache::instance().get(seq.frames.front().image, wanted.front());
      seq.width = first.cols, seq.height = first.rows;
      kept.push_back(std::move(seq));
      continue;
    }
    std::vector<FrameRecord> frames;
    int w = -1, h = -1;
    for (FrameRecord& f : seq.frames) {
      ImageSize size;
      try {
        size = image_size(f.image);
      } catch (const std::runtime_error& e) {
        if (!options.skip_bad) throw;
        ++rep.skipped_frames;
        warn(e.what());
        continue;
      }
      w = w < 0 || w == size.width ? size.width : 0;
      h = h < 0 || h == size.height ? size.height : 0;
      frames.push_back(std::move(f));
    }
    if (frames.empty()) {
      ++rep.skipped_sequences;
      warn(seq.dir + ": no readable image");
      continue;
    }
    seq.frames = std::move(frames);
    if (w > 0 && h > 0) seq.width = w, seq.height = h;
    kept.push_back(std::move(seq));
  }
  index.sequences = std::move(kept);
}

void keep_frames(DatasetIndex& index, const core::SequenceFrameRanges& ranges) {
  for (SequenceRecord& seq : index.sequences) {
    const core::FrameRange& r = ranges.of(seq.name);
    if (r.whole() || seq.frames.empty()) continue;
    const std::string all =
        std::to_string(seq.frames.front().frame) + "-" + std::to_string(seq.frames.back().frame);
    std::erase_if(seq.frames, [&](const FrameRecord& f) { return !r.contains(f.frame); });
    if (seq.frames.empty())
      throw std::runtime_error(seq.name + ": no frame in --frames " + r.text() + " (its frames are " + all +
                               ")");
  }
}

DatasetIndex load_dataset(const std::string& layout, const std::string& root, const DatasetOptions& options) {
  if (layout == "visdrone") return load_visdrone(root, options);
  if (layout == "uavdt") return load_uavdt(root, options);
  if (layout == "mot") return load_mot(root, options);
  throw std::invalid_argument("[load_dataset] expected layout visdrone, uavdt or mot, got '" + layout + "'");
}

int64_t assign_global_ids(DatasetIndex& index) {
  int64_t next = 0;
  for (SequenceRecord& seq : index.sequences) {
    std::map<int64_t, int64_t> ids;
    for (const FrameRecord& f : seq.frames)
      for (const Annotation& a : f.boxes)
        if (a.id >= 0) ids.emplace(a.id, 0);
    for (auto& [id, global] : ids) global = next++;
    for (FrameRecord& f : seq.frames)
      for (Annotation& a : f.boxes)
        if (a.id >= 0) a.id = ids.at(a.id);
  }
  return next;
}

}  // namespace depthmot::train
