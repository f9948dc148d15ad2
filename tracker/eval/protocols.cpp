#include "tracker/eval/protocols.h"

#include <algorithm>
#include <exception>
#include <filesystem>
#include <future>
#include <set>
#include <stdexcept>

#include "tracker/eval/text.h"
#include "tracker/lap.h"

namespace depthmot::tracker::eval {

namespace fs = std::filesystem;
namespace ev = tracker::eval;

namespace {

bool ends_with(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

std::vector<Eigen::Vector4d> boxes_of(const std::vector<EvalRow>& rows) {
  std::vector<Eigen::Vector4d> b;
  b.reserve(rows.size());
  for (const EvalRow& r : rows) b.emplace_back(r.x, r.y, r.w, r.h);
  return b;
}

// Keeps the rows of `frames` for which keep(row) is true; returns the number removed.
template <class F>
long long filter_rows(std::vector<std::vector<EvalRow>>& frames, F keep) {
  long long removed = 0;
  for (auto& rows : frames) {
    auto it = std::stable_partition(rows.begin(), rows.end(), keep);
    removed += rows.end() - it;
    rows.erase(it, rows.end());
  }
  return removed;
}

// Drops from `frames` the boxes at least half inside the frame's ignore regions.
long long drop_in_regions(std::vector<std::vector<EvalRow>>& frames,
                          const std::vector<std::vector<EvalRow>>& regions) {
  long long removed = 0;
  for (size_t t = 0; t < frames.size(); ++t) {
    if (t >= regions.size() || regions[t].empty()) continue;
    auto& rows = frames[t];
    auto it = std::stable_partition(rows.begin(), rows.end(),
                                    [&](const EvalRow& r) { return fraction_inside(r, regions[t]) < 0.5; });
    removed += rows.end() - it;
    rows.erase(it, rows.end());
  }
  return removed;
}

void check_unique_per_frame(const std::vector<std::vector<EvalRow>>& frames, const std::string& path,
                            const std::string& hint) {
  for (const auto& rows : frames) {
    std::set<long long> seen;
    for (const EvalRow& r : rows)
      if (!seen.insert(r.id).second)
        throw std::runtime_error(at_line(path, r.line) + "id " + std::to_string(r.id) +
                                 " appears twice in frame " + std::to_string(r.frame) + hint);
  }
}

// Runs the two readers on two threads; the first one's error wins when both fail (as if run in order).
template <class First, class Second>
std::pair<EvalFile, EvalFile> read_concurrently(First first, Second second) {
  auto a = std::async(std::launch::async, std::move(first));
  std::exception_ptr error;
  EvalFile b;
  try {
    b = second();
  } catch (...) {
    error = std::current_exception();
  }
  EvalFile fa = a.get();
  if (error) std::rethrow_exception(error);
  return {std::move(fa), std::move(b)};
}

// The rows of one sequence by frame, over the length the files and options give (MOT and UAVDT rules).
EvalSequence grouped_sequence(const SequenceFiles& f, const EvalFile& gt, const EvalFile& res,
                              PreparedSequence& out) {
  EvalSequence s;
  s.name = f.name;
  s.gt_path = f.gt_path;
  s.res_path = f.res_path;
  s.seq_length = resolve_seq_length(f.seq_length, f.seqinfo_path, gt, res, &out.length_source);
  s.gt = group_by_frame(gt, s.seq_length);
  s.res = group_by_frame(res, s.seq_length);
  return s;
}

PreparedSequence prepare_mot(const SequenceFiles& f, const ProtocolOptions& opt) {
  const auto [gt, res] = read_concurrently(
      [&] { return read_mot_gt(f.gt_path); },
      [&] { return read_results(f.res_path, /*check_class=*/true, /*check_duplicates=*/true); });
  PreparedSequence out;
  EvalSequence s = grouped_sequence(f, gt, res, out);
  if (opt.preproc) {
    for (size_t t = 0; t < s.res.size(); ++t) {
      const std::vector<size_t> drop = mot_distractor_matches(s.gt[t], s.res[t], opt.mot20, f.gt_path);
      for (auto it = drop.rbegin(); it != drop.rend(); ++it) s.res[t].erase(s.res[t].begin() + long(*it));
      out.dropped_by_preproc += (long long)drop.size();
    }
    filter_rows(s.gt, [](const EvalRow& r) { return r.col_int(7) != 0 && r.col_int(8) == 1; });
  } else {
    filter_rows(s.gt, [](const EvalRow& r) { return r.col_int(7) != 0; });
  }
  out.class_names = {"pedestrian"};
  out.classes.push_back(std::move(s));
  return out;
}

PreparedSequence prepare_visdrone(const SequenceFiles& f, const ProtocolOptions& opt) {
  auto [gt, res] = read_concurrently(
      [&] { return read_eval_file(f.gt_path, 8, "frame,id,x,y,w,h,score,category[,truncation,occlusion]"); },
      [&] { return read_results(f.res_path, /*check_class=*/false, /*check_duplicates=*/false); });
  PreparedSequence out;
  int length = f.seq_length;
  out.length_source = "--seq-length";
  if (length <= 0) {
    length = gt.max_frame;
    out.length_source = "last gt frame";
  }
  const size_t before = res.rows.size();
  res.rows.erase(
      std::remove_if(res.rows.begin(), res.rows.end(), [&](const EvalRow& r) { return r.frame > length; }),
      res.rows.end());
  out.dropped_after_end = (long long)(before - res.rows.size());

  auto gt_frames = group_by_frame(gt, length);
  auto res_frames = group_by_frame(res, length);
  std::vector<std::vector<EvalRow>> regions(static_cast<size_t>(length));
  for (size_t t = 0; t < gt_frames.size(); ++t)
    for (const EvalRow& r : gt_frames[t])
      if (r.col_int(8) == 0 || r.col_int(8) == 11) regions[t].push_back(r);

  auto evaluated = [](long long c) {
    for (const auto& kv : visdrone_eval_classes())
      if (kv.first == c) return true;
    return false;
  };
  filter_rows(gt_frames, [&](const EvalRow& r) { return evaluated(r.col_int(8)) && r.col_int(7) != 0; });
  filter_rows(res_frames, [&](const EvalRow& r) {
    const long long c = r.col_int(8);
    if (opt.per_class && c < 0)
      throw std::runtime_error(at_line(f.res_path, r.line) +
                               "per-class evaluation needs the category in column 8, got " +
                               std::to_string(c));
    return c < 0 || evaluated(c);
  });
  out.dropped_in_ignore_gt = drop_in_regions(gt_frames, regions);
  out.dropped_in_ignore_res = drop_in_regions(res_frames, regions);

  auto make = [&](const std::string& cls_name, int cls) {
    EvalSequence s;
    s.name = f.name;
    s.gt_path = f.gt_path;
    s.res_path = f.res_path;
    s.seq_length = length;
    s.gt = gt_frames;
    s.res = res_frames;
    if (cls >= 0) {
      filter_rows(s.gt, [&](const EvalRow& r) { return r.col_int(8) == cls; });
      filter_rows(s.res, [&](const EvalRow& r) { return r.col_int(8) == cls; });
    }
    const std::string hint = cls >= 0 ? " (class " + cls_name + ")"
                                      : " (all classes merged; ids reused across classes need --per-class)";
    check_unique_per_frame(s.gt, s.gt_path, hint);
    check_unique_per_frame(s.res, s.res_path, hint);
    out.class_names.push_back(cls_name);
    out.classes.push_back(std::move(s));
  };
  if (opt.per_class) {
    for (const auto& kv : visdrone_eval_classes()) make(kv.second, kv.first);
  } else {
    make("all", -1);
  }
  return out;
}

PreparedSequence prepare_uavdt(const SequenceFiles& f) {
  const bool whole = ends_with(fs::path(f.gt_path).filename().string(), "_gt_whole.txt");
  const auto [gt, res] = read_concurrently(
      [&] {
        EvalFile g = read_eval_file(f.gt_path, 7,
                                    whole ? "frame,id,x,y,w,h,out_of_view,occlusion,category"
                                          : "frame,id,x,y,w,h,score,in_view,occlusion");
        check_unique_ids(g);
        return g;
      },
      [&] { return read_results(f.res_path, /*check_class=*/false, /*check_duplicates=*/true); });
  PreparedSequence out;
  EvalSequence s = grouped_sequence(f, gt, res, out);
  if (!whole) filter_rows(s.gt, [](const EvalRow& r) { return r.col_int(7) != 0; });
  if (!f.ignore_path.empty()) {
    const EvalFile ign = read_eval_file(f.ignore_path, 6, "frame,id,x,y,w,h[,...]");
    const auto regions = group_by_frame(ign, s.seq_length);
    out.dropped_in_ignore_gt = drop_in_regions(s.gt, regions);
    out.dropped_in_ignore_res = drop_in_regions(s.res, regions);
  }
  out.class_names = {"car"};
  out.classes.push_back(std::move(s));
  return out;
}

}  // namespace

const char* protocol_name(EvalProtocol p) {
  switch (p) {
    case EvalProtocol::kMot:
      return "mot";
    case EvalProtocol::kVisDrone:
      return "visdrone";
    case EvalProtocol::kUavdt:
      return "uavdt";
  }
  return "?";
}

const std::vector<std::pair<int, std::string>>& visdrone_eval_classes() {
  static const std::vector<std::pair<int, std::string>> k = {
      {1, "pedestrian"}, {4, "car"}, {5, "van"}, {6, "truck"}, {9, "bus"}};
  return k;
}

double fraction_inside(const EvalRow& box, const std::vector<EvalRow>& regions) {
  const double bx1 = box.x, by1 = box.y, bx2 = box.x + box.w, by2 = box.y + box.h;
  const double area = (bx2 - bx1) * (by2 - by1);
  if (!(box.w > 0 && box.h > 0 && area > 0)) return 0;
  // Regions clipped to the box; the area of their union by sweeping x slabs.
  struct R {
    double x1, y1, x2, y2;
  };
  std::vector<R> clip;
  for (const EvalRow& g : regions) {
    R r{std::max(bx1, g.x), std::max(by1, g.y), std::min(bx2, g.x + g.w), std::min(by2, g.y + g.h)};
    if (r.x2 > r.x1 && r.y2 > r.y1) clip.push_back(r);
  }
  if (clip.empty()) return 0;
  std::vector<double> xs;
  for (const R& r : clip) {
    xs.push_back(r.x1);
    xs.push_back(r.x2);
  }
  std::sort(xs.begin(), xs.end());
  xs.erase(std::unique(xs.begin(), xs.end()), xs.end());
  double inside = 0;
  std::vector<std::pair<double, double>> ys;
  for (size_t i = 0; i + 1 < xs.size(); ++i) {
    ys.clear();
    for (const R& r : clip)
      if (r.x1 <= xs[i] && r.x2 >= xs[i + 1]) ys.emplace_back(r.y1, r.y2);
    std::sort(ys.begin(), ys.end());
    double covered = 0, cur1 = 0, cur2 = 0;
    bool open = false;
    for (const auto& y : ys) {
      if (!open || y.first > cur2) {
        if (open) covered += cur2 - cur1;
        cur1 = y.first;
        cur2 = y.second;
        open = true;
      } else {
        cur2 = std::max(cur2, y.second);
      }
    }
    if (open) covered += cur2 - cur1;
    inside += covered * (xs[i + 1] - xs[i]);
  }
  return inside / area;
}

std::vector<size_t> mot_distractor_matches(const std::vector<EvalRow>& gt, const std::vector<EvalRow>& res,
                                           bool mot20, const std::string& gt_path) {
  if (gt.empty() || res.empty()) return {};
  for (const EvalRow& g : gt) {
    const long long c = g.col_int(8);
    if (c < 1 || c > 13)
      throw std::runtime_error(at_line(gt_path, g.line) + "gt class " + std::to_string(c) +
                               " is not a MOTChallenge class (1..13), which --preproc needs");
  }
  Eigen::MatrixXd score = ev::box_iou_matrix(boxes_of(gt), boxes_of(res));
  for (Eigen::Index i = 0; i < score.size(); ++i)
    if (score.data()[i] < 0.5 - ev::kEvalEps) score.data()[i] = 0;
  std::vector<size_t> drop;
  for (const auto& [g, t] : tracker::max_weight_matching(score)) {
    if (!(score(g, t) > 0 + ev::kEvalEps)) continue;
    const long long c = gt[size_t(g)].col_int(8);
    if (c == 2 || c == 7 || c == 8 || c == 12 || (mot20 && c == 6)) drop.push_back(size_t(t));
  }
  std::sort(drop.begin(), drop.end());
  return drop;
}

namespace {

// Keeps frames first..last of every class's sequence (see SequenceFiles::first_frame).
void keep_window(PreparedSequence& p, const SequenceFiles& f) {
  if (f.first_frame < 1 || (f.last_frame != 0 && f.last_frame < f.first_frame))
    throw std::invalid_argument("[prepare_sequence] expected 1 <= first frame <= last frame, got " +
                                std::to_string(f.first_frame) + "-" + std::to_string(f.last_frame));
  if (f.first_frame == 1 && f.last_frame == 0) return;
  const std::string range =
      std::to_string(f.first_frame) + "-" + (f.last_frame ? std::to_string(f.last_frame) : std::string());
  for (size_t c = 0; c < p.classes.size(); ++c) {
    EvalSequence& s = p.classes[c];
    if (f.first_frame > s.seq_length)
      throw std::runtime_error(f.gt_path + ": frames " + range + " start after the sequence's " +
                               std::to_string(s.seq_length) + " frames (" + p.length_source + ")");
    const int end = f.last_frame ? std::min(f.last_frame, s.seq_length) : s.seq_length;
    const size_t b = size_t(f.first_frame - 1), e = size_t(end);
    if (c == 0)
      for (size_t t = 0; t < s.res.size(); ++t)
        if (t < b || t >= e) p.dropped_outside += (long long)s.res[t].size();
    for (auto* frames : {&s.gt, &s.res}) {
      frames->resize(std::min(frames->size(), e));
      frames->erase(frames->begin(), frames->begin() + long(std::min(b, frames->size())));
    }
    s.seq_length = end - f.first_frame + 1;
  }
  p.length_source += ", frames " + range;
}

PreparedSequence prepare_whole_sequence(const SequenceFiles& files, const ProtocolOptions& opt) {
  if (opt.preproc && opt.protocol != EvalProtocol::kMot)
    throw std::invalid_argument(std::string("[prepare_sequence] expected --preproc with protocol mot, got ") +
                                protocol_name(opt.protocol));
  if (opt.per_class && opt.protocol != EvalProtocol::kVisDrone)
    throw std::invalid_argument(
        std::string("[prepare_sequence] expected --per-class with protocol visdrone, got ") +
        protocol_name(opt.protocol));
  switch (opt.protocol) {
    case EvalProtocol::kMot:
      return prepare_mot(files, opt);
    case EvalProtocol::kVisDrone:
      return prepare_visdrone(files, opt);
    case EvalProtocol::kUavdt:
      return prepare_uavdt(files);
  }
  throw std::invalid_argument("[prepare_sequence] unknown protocol");
}

}  // namespace

PreparedSequence prepare_sequence(const SequenceFiles& files, const ProtocolOptions& opt) {
  PreparedSequence p = prepare_whole_sequence(files, opt);
  keep_window(p, files);
  return p;
}

std::vector<SequenceFiles> discover_sequences(const std::string& gt_root, const std::string& res_root,
                                              EvalProtocol protocol) {
  std::error_code ec;
  if (!fs::is_directory(gt_root, ec)) throw std::runtime_error(gt_root + ": not a folder");
  if (!fs::is_directory(res_root, ec)) throw std::runtime_error(res_root + ": not a folder");
  const fs::path gr(gt_root), rr(res_root);
  std::vector<SequenceFiles> out;
  auto list = [&](const fs::path& dir, const std::string& suffix) {
    std::vector<std::string> names;
    for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
      const std::string n = it->path().filename().string();
      if (it->is_regular_file(ec) && ends_with(n, suffix) && n.size() > suffix.size())
        names.push_back(n.substr(0, n.size() - suffix.size()));
    }
    std::sort(names.begin(), names.end());
    return names;
  };
  auto mot_layout = [&]() {
    std::vector<std::string> names;
    for (fs::directory_iterator it(gr, ec), end; !ec && it != end; it.increment(ec))
      if (it->is_directory(ec) && fs::is_regular_file(it->path() / "gt" / "gt.txt", ec))
        names.push_back(it->path().filename().string());
    std::sort(names.begin(), names.end());
    for (const std::string& n : names) {
      SequenceFiles f;
      f.name = n;
      f.gt_path = (gr / n / "gt" / "gt.txt").string();
      if (fs::is_regular_file(gr / n / "seqinfo.ini", ec)) f.seqinfo_path = (gr / n / "seqinfo.ini").string();
      if (protocol == EvalProtocol::kUavdt && fs::is_regular_file(gr / n / "gt" / "gt_ignore.txt", ec))
        f.ignore_path = (gr / n / "gt" / "gt_ignore.txt").string();
      out.push_back(f);
    }
  };
  if (protocol == EvalProtocol::kMot) {
    mot_layout();
  } else if (protocol == EvalProtocol::kVisDrone) {
    const fs::path ann = fs::is_directory(gr / "annotations", ec) ? gr / "annotations" : gr;
    for (const std::string& n : list(ann, ".txt")) {
      SequenceFiles f;
      f.name = n;
      f.gt_path = (ann / (n + ".txt")).string();
      out.push_back(f);
    }
  } else {
    std::string suffix = "_gt_whole.txt";
    std::vector<std::string> names = list(gr, suffix);
    if (names.empty()) {
      suffix = "_gt.txt";
      names = list(gr, suffix);
    }
    for (const std::string& n : names) {
      SequenceFiles f;
      f.name = n;
      f.gt_path = (gr / (n + suffix)).string();
      if (fs::is_regular_file(gr / (n + "_gt_ignore.txt"), ec))
        f.ignore_path = (gr / (n + "_gt_ignore.txt")).string();
      out.push_back(f);
    }
    if (out.empty()) mot_layout();
  }
  if (out.empty())
    throw std::runtime_error(gt_root + ": no sequences found for protocol " + protocol_name(protocol));
  for (SequenceFiles& f : out) {
    f.res_path = (rr / (f.name + ".txt")).string();
    if (!fs::is_regular_file(f.res_path, ec))
      throw std::runtime_error(f.res_path + ": result file missing for sequence " + f.name);
  }
  return out;
}

ev::MetricsResult class_average(const std::vector<ev::MetricsResult>& per_class) {
  ev::MetricsResult r;
  if (per_class.empty()) return r;
  const double n = double(per_class.size());
  auto mean = [&](auto member_of) {
    double s = 0;
    for (const auto& c : per_class) s += member_of(c);
    return s / n;
  };
  auto mean_arr = [&](auto member_of) {
    ev::AlphaArray a{};
    for (const auto& c : per_class)
      for (int i = 0; i < ev::kNumAlphas; ++i) a[size_t(i)] += member_of(c)[size_t(i)];
    for (double& v : a) v /= n;
    return a;
  };
  ev::HotaResult& h = r.hota;
  h.hota = mean_arr([](const auto& c) { return c.hota.hota; });
  h.det_a = mean_arr([](const auto& c) { return c.hota.det_a; });
  h.ass_a = mean_arr([](const auto& c) { return c.hota.ass_a; });
  h.det_re = mean_arr([](const auto& c) { return c.hota.det_re; });
  h.det_pr = mean_arr([](const auto& c) { return c.hota.det_pr; });
  h.ass_re = mean_arr([](const auto& c) { return c.hota.ass_re; });
  h.ass_pr = mean_arr([](const auto& c) { return c.hota.ass_pr; });
  h.loc_a = mean_arr([](const auto& c) { return c.hota.loc_a; });
  h.owta = mean_arr([](const auto& c) { return c.hota.owta; });
  for (const auto& c : per_class)
    for (int i = 0; i < ev::kNumAlphas; ++i) {
      h.tp[size_t(i)] += c.hota.tp[size_t(i)];
      h.fn[size_t(i)] += c.hota.fn[size_t(i)];
      h.fp[size_t(i)] += c.hota.fp[size_t(i)];
    }
  h.hota0 = mean([](const auto& c) { return c.hota.hota0; });
  h.loc_a0 = mean([](const auto& c) { return c.hota.loc_a0; });
  h.hota_loc_a0 = mean([](const auto& c) { return c.hota.hota_loc_a0; });

  ev::ClearResult& k = r.clear;
  for (const auto& c : per_class) {
    k.tp += c.clear.tp;
    k.fn += c.clear.fn;
    k.fp += c.clear.fp;
    k.idsw += c.clear.idsw;
    k.mt += c.clear.mt;
    k.pt += c.clear.pt;
    k.ml += c.clear.ml;
    k.frag += c.clear.frag;
    k.frames += c.clear.frames;
  }
  k.mota = mean([](const auto& c) { return c.clear.mota; });
  k.motp = mean([](const auto& c) { return c.clear.motp; });
  k.moda = mean([](const auto& c) { return c.clear.moda; });
  k.clr_re = mean([](const auto& c) { return c.clear.clr_re; });
  k.clr_pr = mean([](const auto& c) { return c.clear.clr_pr; });
  k.mtr = mean([](const auto& c) { return c.clear.mtr; });
  k.ptr = mean([](const auto& c) { return c.clear.ptr; });
  k.mlr = mean([](const auto& c) { return c.clear.mlr; });
  k.smota = mean([](const auto& c) { return c.clear.smota; });
  k.clr_f1 = mean([](const auto& c) { return c.clear.clr_f1; });
  k.fp_per_frame = mean([](const auto& c) { return c.clear.fp_per_frame; });
  k.motal = mean([](const auto& c) { return c.clear.motal; });
  k.motp_sum = mean([](const auto& c) { return c.clear.motp_sum; });

  ev::IdentityResult& d = r.identity;
  for (const auto& c : per_class) {
    d.idtp += c.identity.idtp;
    d.idfn += c.identity.idfn;
    d.idfp += c.identity.idfp;
  }
  d.idf1 = mean([](const auto& c) { return c.identity.idf1; });
  d.idr = mean([](const auto& c) { return c.identity.idr; });
  d.idp = mean([](const auto& c) { return c.identity.idp; });
  return r;
}

ev::MetricsResult detection_average(const std::vector<ev::MetricsResult>& per_class) {
  return ev::combine_sequences(per_class);
}

// ---------------------------------------------------------------------------------------------------------
// Command line

EvalReport evaluate_sequences(const std::vector<SequenceFiles>& files, const ProtocolOptions& opt,
                              std::vector<std::string>* notes) {
  EvalReport rep;
  for (const SequenceFiles& f : files) {
    if (f.name == "COMBINED") throw std::runtime_error(f.gt_path + ": a sequence may not be named COMBINED");
    const PreparedSequence p = prepare_sequence(f, opt);
    if (rep.blocks.empty())
      for (const std::string& c : p.class_names) rep.blocks.push_back({c, {}});
    for (size_t c = 0; c < p.classes.size(); ++c)
      rep.blocks[c].rows.emplace_back(f.name, ev::compute_metrics(build_sequence_data(p.classes[c])));
    if (notes) {
      std::string n = f.name + ": " + std::to_string(p.classes.empty() ? 0 : p.classes[0].seq_length) +
                      " frames (" + p.length_source + ")";
      if (p.dropped_by_preproc)
        n += ", " + std::to_string(p.dropped_by_preproc) + " distractor results removed";
      if (p.dropped_in_ignore_gt || p.dropped_in_ignore_res)
        n += ", in ignore regions " + std::to_string(p.dropped_in_ignore_gt) + " gt / " +
             std::to_string(p.dropped_in_ignore_res) + " result boxes dropped";
      if (p.dropped_after_end)
        n += ", " + std::to_string(p.dropped_after_end) + " result rows after the end dropped";
      if (p.dropped_outside)
        n += ", " + std::to_string(p.dropped_outside) + " result rows outside the frames dropped";
      notes->push_back(n);
    }
  }
  std::vector<ev::MetricsResult> per_class;
  for (auto& b : rep.blocks) {
    std::vector<ev::MetricsResult> seqs;
    for (const auto& row : b.rows) seqs.push_back(row.second);
    b.rows.emplace_back("COMBINED", ev::combine_sequences(seqs));
    per_class.push_back(b.rows.back().second);
  }
  if (opt.per_class) {
    rep.class_combined.emplace_back("cls_comb_cls_av", class_average(per_class));
    rep.class_combined.emplace_back("cls_comb_det_av", detection_average(per_class));
  }
  return rep;
}

namespace {

// <seq>/gt/gt.txt -> <seq>; M0101_gt_whole.txt / M0101_gt.txt -> M0101; else the file's stem.
std::string sequence_name_of(const std::string& gt_path) {
  const fs::path p(gt_path);
  std::string stem = p.stem().string();
  if (stem == "gt" && p.parent_path().filename() == "gt" && !p.parent_path().parent_path().filename().empty())
    return p.parent_path().parent_path().filename().string();
  for (const char* suffix : {"_gt_whole", "_gt"})
    if (ends_with(stem, suffix) && stem.size() > std::string(suffix).size())
      return stem.substr(0, stem.size() - std::string(suffix).size());
  return stem;
}

std::string default_ignore_of(const std::string& gt_path) {
  const fs::path p(gt_path);
  const std::string n = p.filename().string();
  for (const char* suffix : {"_gt_whole.txt", "_gt.txt"})
    if (ends_with(n, suffix))
      return (p.parent_path() / (n.substr(0, n.size() - std::string(suffix).size()) + "_gt_ignore.txt"))
          .string();
  return (p.parent_path() / (p.stem().string() + "_ignore.txt")).string();  // gt/gt.txt -> gt/gt_ignore.txt
}

}  // namespace

SequenceFiles sequence_files(const std::string& gt, const std::string& res, EvalProtocol protocol,
                             const std::string& name, int seq_length, const std::string& seqinfo,
                             const std::string& ignore) {
  SequenceFiles f;
  f.gt_path = gt;
  f.res_path = res;
  f.name = name.empty() ? sequence_name_of(gt) : name;
  f.seq_length = seq_length;
  f.seqinfo_path = seqinfo;
  std::error_code ec;
  const fs::path auto_ini = fs::path(gt).parent_path().parent_path() / "seqinfo.ini";
  if (f.seqinfo_path.empty() && f.seq_length == 0 && protocol != EvalProtocol::kVisDrone &&
      fs::path(gt).filename() == "gt.txt" && fs::is_regular_file(auto_ini, ec))
    f.seqinfo_path = auto_ini.string();
  if (protocol == EvalProtocol::kUavdt) {
    f.ignore_path = ignore;
    if (f.ignore_path.empty() && fs::is_regular_file(default_ignore_of(gt), ec))
      f.ignore_path = default_ignore_of(gt);
  }
  for (const std::string* path : {&f.gt_path, &f.res_path, &f.ignore_path, &f.seqinfo_path})
    if (!path->empty() && !fs::is_regular_file(*path, ec)) throw std::runtime_error(*path + ": no such file");
  return f;
}

}  // namespace depthmot::tracker::eval
