#include "tracker/eval/readers.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <memory>
#include <stdexcept>
#include <unordered_map>
#include <unordered_set>

#include "tracker/eval/metrics.h"
#include "tracker/eval/seqinfo.h"
#include "tracker/eval/text.h"

namespace depthmot::tracker::eval {

namespace {

bool is_blank(char c) {
  return c == ' ' || c == '\t' || c == '\r' || c == '\v' || c == '\f';
}

// Python float() of [b, e): optional sign, decimal / exponent notation, inf, nan.
bool parse_number(const char* b, const char* e, double& out) {
  if (b == e) return false;
  if (*b == '+') ++b;
  if (b == e || *b == '+') return false;
  auto [p, ec] = std::from_chars(b, e, out);
  return ec == std::errc() && p == e;
}

using Field = std::pair<const char*, const char*>;
constexpr size_t kMaxColumns = 64;

// Splits the stripped line [b, e) into `out`: at commas (spaces around a field ignored, one trailing empty
// field dropped) or at runs of blanks.
void split_fields(const char* b, const char* e, bool comma, std::vector<Field>& out) {
  out.clear();
  // One more field than a row may have is enough to refuse it (a one-line file of 25M columns took 1 GB).
  auto add = [&](const char* fb, const char* fe) {
    if (out.size() <= kMaxColumns) out.emplace_back(fb, fe);
  };
  if (comma) {
    const char* f = b;
    while (true) {
      const char* c = static_cast<const char*>(std::memchr(f, ',', static_cast<size_t>(e - f)));
      const char* fe = c ? c : e;
      const char* x = f;
      const char* y = fe;
      while (x < y && is_blank(*x)) ++x;
      while (y > x && is_blank(y[-1])) --y;
      add(x, y);
      if (!c) break;
      f = c + 1;
    }
    if (out.size() > 1 && out.back().first == out.back().second) out.pop_back();
  } else {
    const char* f = b;
    while (f < e) {
      while (f < e && is_blank(*f)) ++f;
      if (f == e) break;
      const char* fe = f;
      while (fe < e && !is_blank(*fe)) ++fe;
      add(f, fe);
      f = fe;
    }
  }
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
  std::FILE* fp = std::fopen(path.c_str(), "rb");
  if (!fp) throw std::runtime_error(path + ": cannot open file");
  std::unique_ptr<std::FILE, int (*)(std::FILE*)> closer(fp, &std::fclose);
  EvalFile file;
  file.path = path;
  size_t file_size = 0;
  if (std::fseek(fp, 0, SEEK_END) == 0) {
    const long size = std::ftell(fp);
    if (size > 0) file_size = static_cast<size_t>(size);
    file.rows.reserve(file_size / 12 + 1);  // the shortest row has 12 bytes
    std::rewind(fp);
  }
  // frame -> (columns, first line); frames are usually contiguous, so the last one is checked first.
  std::unordered_map<int, std::pair<int, int>> frame_cols;
  int last_frame = 0, last_cols = -1;
  int delimiter = -1;  // -1 undecided, 1 comma, 0 whitespace
  int line_no = 0;
  std::vector<Field> fields;

  auto parse_line = [&](const char* b, const char* e) {
    if (++line_no == 1 && e - b >= 3 && std::memcmp(b, "\xEF\xBB\xBF", 3) == 0) b += 3;  // a UTF-8 BOM
    while (b < e && (is_blank(*b) || *b == '\n')) ++b;
    while (e > b && (is_blank(e[-1]) || e[-1] == '\n')) --e;
    if (b == e) return;
    if (delimiter < 0) delimiter = std::memchr(b, ',', static_cast<size_t>(e - b)) ? 1 : 0;
    split_fields(b, e, delimiter == 1, fields);
    const int n = int(fields.size());
    if (n > int(kMaxColumns))
      throw std::runtime_error(at_line(path, line_no) + "more than " + std::to_string(kMaxColumns) +
                               " columns (MOTChallenge and VisDrone rows have at most 10)");
    if (n < min_columns)
      throw std::runtime_error(at_line(path, line_no) + "expected at least " + std::to_string(min_columns) +
                               " columns (" + layout + "), got " + std::to_string(n));
    double v[10] = {};
    for (int c = 0; c < n; ++c) {
      double x = 0;
      const auto [fb, fe] = fields[size_t(c)];
      if (fb == fe)
        throw std::runtime_error(at_line(path, line_no) + "malformed row: empty field in column " +
                                 std::to_string(c + 1));
      if (!parse_number(fb, fe, x))
        throw std::runtime_error(at_line(path, line_no) + "malformed row: column " + std::to_string(c + 1) +
                                 " is not a number ('" + std::string(fb, fe) + "')");
      if (c < 8 && !std::isfinite(x))
        throw std::runtime_error(at_line(path, line_no) + "malformed row: column " + std::to_string(c + 1) +
                                 " is not finite ('" + std::string(fb, fe) + "')");
      if (c < 10) v[c] = x;
    }
    if (std::abs(v[0]) > double(kMaxEvalFrame) || std::abs(v[1]) >= 9.2e18)
      throw std::runtime_error(at_line(path, line_no) +
                               "malformed row: frame or id out of range (frames up to " +
                               std::to_string(kMaxEvalFrame) + ")");
    EvalRow& r = file.rows.emplace_back();
    r.frame = int(py_int(v[0]));
    r.id = py_int(v[1]);
    r.x = v[2];
    r.y = v[3];
    r.w = v[4];
    r.h = v[5];
    for (int c = 6; c < std::min(n, 10); ++c) r.tail[size_t(c - 6)] = v[c];
    r.num_cols = n;
    r.line = line_no;
    if (r.frame != last_frame || last_cols < 0) {
      auto [it, fresh] = frame_cols.try_emplace(r.frame, n, line_no);
      last_frame = r.frame;
      last_cols = it->second.first;
    }
    if (last_cols != n) {
      const auto& first = frame_cols.at(r.frame);
      throw std::runtime_error(at_line(path, line_no) + "malformed row: " + std::to_string(n) +
                               " columns, but line " + std::to_string(first.second) + " of the same frame " +
                               std::to_string(r.frame) + " has " + std::to_string(first.first) +
                               " (TrackEval reads a frame as one numeric array)");
    }
    file.max_frame = std::max(file.max_frame, r.frame);
  };

  // Reads in chunks into one reused buffer (no page touched per byte of the file), of 1 MiB or the file's
  // size when smaller.
  std::vector<char> buf(std::clamp<size_t>(file_size + 1, 4096, size_t(1) << 20));
  size_t have = 0;
  while (true) {
    if (have == buf.size()) buf.resize(buf.size() * 2);  // a line longer than the buffer
    const size_t got = std::fread(buf.data() + have, 1, buf.size() - have, fp);
    if (got == 0) {
      if (std::ferror(fp)) throw std::runtime_error(path + ": read error");
      if (have > 0) parse_line(buf.data(), buf.data() + have);
      break;
    }
    have += got;
    const char* b = buf.data();
    const char* end = buf.data() + have;
    while (const char* nl = static_cast<const char*>(std::memchr(b, '\n', static_cast<size_t>(end - b)))) {
      parse_line(b, nl);
      b = nl + 1;
    }
    have = static_cast<size_t>(end - b);
    std::memmove(buf.data(), b, have);
  }
  return file;
}

namespace {

struct Duplicate {
  int line = 0, first_line = 0;  // line 0: none
  long long id = 0;
  int frame = 0;
};

// The first row (in file order) of `rows`, the rows of one frame, whose id appeared before in that frame.
Duplicate first_duplicate(const std::vector<const EvalRow*>& rows,
                          std::vector<std::pair<long long, int>>& buf) {
  buf.clear();
  for (const EvalRow* r : rows) buf.emplace_back(r->id, r->line);
  std::sort(buf.begin(), buf.end());
  Duplicate d;
  size_t run = 0;
  for (size_t i = 1; i < buf.size(); ++i) {
    if (buf[i].first != buf[i - 1].first)
      run = i;
    else if (d.line == 0 || buf[i].second < d.line)
      d = {buf[i].second, buf[run].second, buf[i].first, rows.front()->frame};
  }
  return d;
}

[[noreturn]] void throw_duplicate(const std::string& path, const Duplicate& d) {
  throw std::runtime_error(at_line(path, d.line) + "id " + std::to_string(d.id) + " appears twice in frame " +
                           std::to_string(d.frame) + " (first at line " + std::to_string(d.first_line) + ")");
}

}  // namespace

void check_unique_ids(const EvalFile& file) {
  // Rows bucketed by frame (a counting sort over the frame range), then each frame's ids sorted.
  if (file.rows.empty()) return;
  int lo = file.rows.front().frame, hi = lo;
  for (const EvalRow& r : file.rows) {
    lo = std::min(lo, r.frame);
    hi = std::max(hi, r.frame);
  }
  std::vector<const EvalRow*> order(file.rows.size());
  std::vector<int> start;  // order[start[f], start[f + 1]) are the rows of one frame
  if (size_t(hi - lo) <= 4 * file.rows.size() + 1024) {
    start.assign(size_t(hi - lo) + 2, 0);
    for (const EvalRow& r : file.rows) ++start[size_t(r.frame - lo) + 1];
    for (size_t k = 1; k < start.size(); ++k) start[k] += start[k - 1];
    std::vector<int> fill(start.begin(), start.end() - 1);
    for (const EvalRow& r : file.rows) order[size_t(fill[size_t(r.frame - lo)]++)] = &r;
  } else {
    // Few rows over a wide frame range (up to 2 * kMaxEvalFrame): a stable sort instead of the counting
    // sort's table of the whole range.
    for (size_t k = 0; k < order.size(); ++k) order[k] = &file.rows[k];
    std::stable_sort(order.begin(), order.end(),
                     [](const EvalRow* a, const EvalRow* b) { return a->frame < b->frame; });
    for (size_t k = 0; k < order.size(); ++k)
      if (k == 0 || order[k]->frame != order[k - 1]->frame) start.push_back(int(k));
    start.push_back(int(order.size()));
  }
  Duplicate worst;  // the first duplicate in the file over all frames
  std::vector<const EvalRow*> rows;
  std::vector<std::pair<long long, int>> buf;
  for (size_t f = 0; f + 1 < start.size(); ++f) {
    if (start[f + 1] - start[f] < 2) continue;
    rows.assign(order.begin() + start[f], order.begin() + start[f + 1]);
    const Duplicate d = first_duplicate(rows, buf);
    if (d.line > 0 && (worst.line == 0 || d.line < worst.line)) worst = d;
  }
  if (worst.line > 0) throw_duplicate(file.path, worst);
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
  std::vector<size_t> count(out.size(), 0);
  for (const EvalRow& r : file.rows) ++count[size_t(r.frame - 1)];
  for (size_t t = 0; t < out.size(); ++t) out[t].reserve(count[t]);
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
    std::unordered_set<long long> seen;
    std::vector<const EvalRow*> rows;
    std::vector<std::pair<long long, int>> buf;
    for (const auto& frame : frames) {
      rows.clear();
      for (const EvalRow& r : frame) {
        if (r.id < 0)
          throw std::runtime_error(at_line(path, r.line) + "negative id " + std::to_string(r.id) +
                                   " (TrackEval's id relabelling does not support negative ids)");
        rows.push_back(&r);
        seen.insert(r.id);
      }
      if (rows.size() < 2) continue;
      if (const Duplicate d = first_duplicate(rows, buf); d.line > 0) throw_duplicate(path, d);
    }
    std::vector<long long> ids(seen.begin(), seen.end());
    std::sort(ids.begin(), ids.end());
    return ids;
  };
  const std::vector<long long> gt_map = relabel(seq.gt, seq.gt_path);
  const std::vector<long long> res_map = relabel(seq.res, seq.res_path);
  auto label = [](const std::vector<long long>& ids, long long id) {
    return int(std::lower_bound(ids.begin(), ids.end(), id) - ids.begin());
  };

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
    d.gt_ids[t].reserve(seq.gt[t].size());
    d.tracker_ids[t].reserve(seq.res[t].size());
    for (const EvalRow& r : seq.gt[t]) {
      d.gt_ids[t].push_back(label(gt_map, r.id));
      gb.emplace_back(r.x, r.y, r.w, r.h);
    }
    for (const EvalRow& r : seq.res[t]) {
      d.tracker_ids[t].push_back(label(res_map, r.id));
      tb.emplace_back(r.x, r.y, r.w, r.h);
    }
    d.num_gt_dets += (long long)gb.size();
    d.num_tracker_dets += (long long)tb.size();
    d.similarity[t] = tracker::eval::box_iou_sparse(gb, tb);
  }
  return d;
}

}  // namespace depthmot::tracker::eval
