// TrackEval-identical metrics (tracker/eval): building blocks and golden cases from
// tools/trackeval_golden.py.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <map>
#include <random>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "tracker/eval/metrics.h"
#include "tracker/eval/numpy_sum.h"
#include "tracker/lap.h"

using namespace depthmot::tracker::eval;

namespace {

const std::string kEvalDir = std::string(DEPTHMOT_FIXTURE_DIR) + "/eval/";

std::string read_text(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path + ": cannot open");
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

struct Row {
  int id;
  Eigen::Vector4d box;
  double conf;
};

// frame -> rows in file order; comma separated MOTChallenge text (the fixtures' format only).
std::map<int, std::vector<Row>> read_mot(const std::string& path) {
  std::map<int, std::vector<Row>> out;
  std::istringstream in(read_text(path));
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty()) continue;
    std::vector<double> v;
    std::stringstream ls(line);
    std::string tok;
    while (std::getline(ls, tok, ',')) v.push_back(std::stod(tok));
    if (v.size() < 7) throw std::runtime_error(path + ": short row '" + line + "'");
    // TrackEval: frame = int(float(col0)), id = float -> int, conf column 6.
    out[static_cast<int>(v[0])].push_back(
        {static_cast<int>(v[1]), Eigen::Vector4d(v[2], v[3], v[4], v[5]), v[6]});
  }
  return out;
}

int read_seq_length(const std::string& path) {
  std::istringstream in(read_text(path));
  std::string line;
  while (std::getline(in, line))
    if (line.rfind("seqLength=", 0) == 0) return std::stoi(line.substr(10));
  throw std::runtime_error(path + ": no seqLength");
}

// SequenceData the way MotChallenge2DBox builds it with DO_PREPROC False: gt rows kept iff int(conf) != 0,
// ids relabelled to the sorted unique ids, similarity = IoU of the kept rows.
SequenceData load_case(const std::string& name) {
  const std::string dir = kEvalDir + name + "/";
  const auto gt = read_mot(dir + "gt.txt");
  const auto trk = read_mot(dir + "tracker.txt");
  SequenceData seq;
  seq.num_timesteps = read_seq_length(dir + "seqinfo.ini");
  std::vector<std::vector<int>> raw_gt(seq.num_timesteps), raw_trk(seq.num_timesteps);
  std::vector<int> gt_u, trk_u;
  for (int t = 0; t < seq.num_timesteps; ++t) {
    std::vector<Eigen::Vector4d> gb, tb;
    if (auto it = gt.find(t + 1); it != gt.end())
      for (const Row& r : it->second)
        if (static_cast<long long>(r.conf) != 0) {
          raw_gt[t].push_back(r.id);
          gb.push_back(r.box);
        }
    if (auto it = trk.find(t + 1); it != trk.end())
      for (const Row& r : it->second) {
        raw_trk[t].push_back(r.id);
        tb.push_back(r.box);
      }
    seq.similarity.push_back(box_iou_sparse(gb, tb));
    CHECK(seq.similarity.back().size() == sparse_similarity(box_iou_matrix(gb, tb)).size());
    gt_u.insert(gt_u.end(), raw_gt[t].begin(), raw_gt[t].end());
    trk_u.insert(trk_u.end(), raw_trk[t].begin(), raw_trk[t].end());
  }
  auto uniq = [](std::vector<int>& v) {
    std::sort(v.begin(), v.end());
    v.erase(std::unique(v.begin(), v.end()), v.end());
  };
  uniq(gt_u);
  uniq(trk_u);
  auto relabel = [](const std::vector<int>& u, int id) {
    return static_cast<int>(std::lower_bound(u.begin(), u.end(), id) - u.begin());
  };
  for (int t = 0; t < seq.num_timesteps; ++t) {
    seq.gt_ids.emplace_back();
    seq.tracker_ids.emplace_back();
    for (int id : raw_gt[t]) seq.gt_ids.back().push_back(relabel(gt_u, id));
    for (int id : raw_trk[t]) seq.tracker_ids.back().push_back(relabel(trk_u, id));
    seq.num_gt_dets += static_cast<long long>(raw_gt[t].size());
    seq.num_tracker_dets += static_cast<long long>(raw_trk[t].size());
  }
  seq.num_gt_ids = static_cast<int>(gt_u.size());
  seq.num_tracker_ids = static_cast<int>(trk_u.size());
  return seq;
}

// The flat expected.json written by tools/trackeval_golden.py: "key": number or "key": [numbers].
std::map<std::string, std::vector<double>> read_expected(const std::string& path) {
  const std::string s = read_text(path);
  std::map<std::string, std::vector<double>> out;
  size_t p = 0;
  while ((p = s.find('"', p)) != std::string::npos) {
    const size_t q = s.find('"', p + 1);
    const std::string key = s.substr(p + 1, q - p - 1);
    size_t v = s.find(':', q) + 1;
    while (s[v] == ' ') ++v;
    std::vector<double> vals;
    const bool array = s[v] == '[';
    size_t end = array ? s.find(']', v) : s.find_first_of(",}", v);
    std::stringstream vs(s.substr(array ? v + 1 : v, end - (array ? v + 1 : v)));
    std::string tok;
    while (std::getline(vs, tok, ',')) vals.push_back(std::stod(tok));
    out[key] = vals;
    p = end + 1;
  }
  if (out.empty()) throw std::runtime_error(path + ": no fields");
  return out;
}

// Every field of TrackEval's result, under its names (per-alpha arrays as "<name>@alpha").
std::map<std::string, std::vector<double>> all_fields(const MetricsResult& r) {
  std::map<std::string, std::vector<double>> out;
  for (const auto& [k, v] : summary_fields(r)) out[k] = {v};
  const ClearResult& c = r.clear;
  out["CLR_F1"] = {c.clr_f1};
  out["FP_per_frame"] = {c.fp_per_frame};
  out["MOTAL"] = {c.motal};
  out["MOTP_sum"] = {c.motp_sum};
  out["CLR_Frames"] = {static_cast<double>(c.frames)};
  const HotaResult& h = r.hota;
  const std::pair<const char*, const AlphaArray*> arrays[] = {
      {"HOTA", &h.hota},    {"DetA", &h.det_a},   {"AssA", &h.ass_a},
      {"DetRe", &h.det_re}, {"DetPr", &h.det_pr}, {"AssRe", &h.ass_re},
      {"AssPr", &h.ass_pr}, {"LocA", &h.loc_a},   {"OWTA", &h.owta}};
  for (const auto& [name, arr] : arrays) out[std::string(name) + "@alpha"] = {arr->begin(), arr->end()};
  const std::pair<const char*, const AlphaCounts*> counts[] = {
      {"HOTA_TP", &h.tp}, {"HOTA_FN", &h.fn}, {"HOTA_FP", &h.fp}};
  for (const auto& [name, arr] : counts) out[std::string(name) + "@alpha"] = {arr->begin(), arr->end()};
  return out;
}

bool is_count(const std::string& key) {
  static const char* names[] = {"CLR_TP", "CLR_FN", "CLR_FP",  "IDSW",       "MT",
                                "PT",     "ML",     "Frag",    "CLR_Frames", "IDTP",
                                "IDFN",   "IDFP",   "HOTA_TP", "HOTA_FN",    "HOTA_FP"};
  const std::string base = key.substr(0, key.find('@'));
  return std::find(std::begin(names), std::end(names), base) != std::end(names);
}

double g_max_abs_diff = 0.0;

// Compares every expected field (counts exactly, ratios to 1e-9); returns the number of fields checked.
int check_against(const std::string& label, const MetricsResult& got_res, const std::string& expected_path) {
  const auto expected = read_expected(expected_path);
  const auto got = all_fields(got_res);
  int checked = 0;
  for (const auto& [key, ev] : expected) {
    INFO(label << " field " << key);
    const auto it = got.find(key);
    REQUIRE(it != got.end());
    REQUIRE(it->second.size() == ev.size());
    for (size_t i = 0; i < ev.size(); ++i) {
      INFO("index " << i << ": got " << it->second[i] << ", TrackEval " << ev[i]);
      const double d = std::abs(it->second[i] - ev[i]);
      g_max_abs_diff = std::max(g_max_abs_diff, d);
      if (d > 0 && std::getenv("DEPTHMOT_EVAL_REPORT"))
        std::cout << "[eval-metrics] " << label << " " << key << "[" << i << "] differs by " << d << "\n";
      if (is_count(key))
        CHECK(it->second[i] == ev[i]);
      else
        CHECK(d <= 1e-9);
    }
    ++checked;
  }
  // All fields TrackEval reports (summary + arrays) are present in the fixture.
  CHECK(checked == static_cast<int>(got.size()));
  return checked;
}

std::vector<std::string> golden_cases() {
  std::istringstream in(read_text(kEvalDir + "COMBINED/cases.txt"));
  std::vector<std::string> out;
  std::string line;
  while (std::getline(in, line))
    if (!line.empty()) out.push_back(line);
  return out;
}

SequenceData two_frame_sequence() {
  // gt id 0 in both frames; tracker id 0 covers it in frame 0 (IoU 1), tracker id 1 in frame 1 (IoU 0.6).
  SequenceData seq;
  seq.num_timesteps = 2;
  seq.num_gt_ids = 1;
  seq.num_tracker_ids = 2;
  seq.num_gt_dets = 2;
  seq.num_tracker_dets = 2;
  seq.gt_ids = {{0}, {0}};
  seq.tracker_ids = {{0}, {1}};
  const Eigen::Vector4d g(0, 0, 10, 10);
  seq.similarity = {box_iou_sparse({g}, {Eigen::Vector4d(0, 0, 10, 10)}),
                    box_iou_sparse({g}, {Eigen::Vector4d(0, 0, 10, 6)})};
  return seq;
}

}  // namespace

TEST_CASE("hota alphas are bit-identical to np.arange(0.05, 0.99, 0.05)", "[eval-metrics]") {
  const AlphaArray& a = hota_alphas();
  REQUIRE(a.size() == 19);
  CHECK(a[0] == 0.05);
  CHECK(a[2] == 0.15000000000000002);
  CHECK(a[6] == 0.35000000000000003);
  CHECK(a[9] == 0.5);
  CHECK(a[14] == 0.7500000000000001);
  CHECK(a[18] == 0.9500000000000001);
  int above = 0;
  for (int i = 0; i < 19; ++i) {
    const double k20 = (i + 1) / 20.0;
    CHECK((a[i] == k20 || a[i] == std::nextafter(k20, 1.0)));
    above += a[i] != k20;
  }
  CHECK(above == 9);  // indices 2, 6, 11, 12, 13, 14, 16, 17, 18 (numpy agrees)
}

TEST_CASE("box_iou follows TrackEval's xywh formula and eps rule", "[eval-metrics]") {
  const Eigen::Vector4d a(0, 0, 10, 10);
  CHECK(box_iou(a, a) == 1.0);
  CHECK(box_iou(a, Eigen::Vector4d(0, 0, 10, 20)) == 0.5);
  CHECK(box_iou(a, Eigen::Vector4d(5, 0, 10, 10)) == Approx(50.0 / 150.0).epsilon(1e-15));
  CHECK(box_iou(a, Eigen::Vector4d(20, 20, 5, 5)) == 0.0);
  // Degenerate areas (<= eps) give 0 even for identical boxes; 1e-14 is above eps.
  const Eigen::Vector4d tiny(3, 3, 1e-9, 1e-9);
  CHECK(box_iou(tiny, tiny) == 0.0);
  const Eigen::Vector4d zero_w(3, 3, 0, 5);
  CHECK(box_iou(zero_w, zero_w) == 0.0);
  const Eigen::Vector4d small(3, 3, 1e-7, 1e-7);
  CHECK(box_iou(small, small) == 1.0);
  // Areas come from (x + w) - x, so a decimal box need not give exactly 0.5 (found by the golden script).
  CHECK(box_iou(Eigen::Vector4d(202.97, 1.07, 10.8, 9.4), Eigen::Vector4d(202.97, 1.07, 10.8, 18.8)) ==
        std::nextafter(0.5, 0.0));

  const Eigen::MatrixXd m = box_iou_matrix({a, Eigen::Vector4d(5, 0, 10, 10)}, {a});
  REQUIRE(m.rows() == 2);
  REQUIRE(m.cols() == 1);
  CHECK(m(0, 0) == 1.0);
  CHECK(m(1, 0) == box_iou(Eigen::Vector4d(5, 0, 10, 10), a));
  CHECK(box_iou_matrix({}, {a}).rows() == 0);
  CHECK(box_iou_matrix({}, {a}).cols() == 1);
  CHECK(box_iou_matrix({a}, {}).cols() == 0);
}

TEST_CASE("hand-computed two-frame HOTA, CLEAR and Identity", "[eval-metrics]") {
  const MetricsResult r = compute_metrics(two_frame_sequence());
  const HotaResult& h = r.hota;
  // alpha <= 0.6000000000000001 (indices 0..11): both frames match, gt 0 splits over 2 tracker ids.
  for (int a = 0; a < 19; ++a) {
    INFO("alpha index " << a);
    if (a <= 11) {
      CHECK(h.tp[a] == 2);
      CHECK(h.fn[a] == 0);
      CHECK(h.det_a[a] == 1.0);
      CHECK(h.ass_a[a] == 0.5);  // (1 / (2 + 1 - 1) + 1 / 2) / 2
      CHECK(h.ass_re[a] == 0.5);
      CHECK(h.ass_pr[a] == 1.0);
      CHECK(h.loc_a[a] == Approx(0.8).epsilon(1e-15));
      CHECK(h.hota[a] == Approx(std::sqrt(0.5)).epsilon(1e-15));
    } else {
      CHECK(h.tp[a] == 1);
      CHECK(h.fn[a] == 1);
      CHECK(h.fp[a] == 1);
      CHECK(h.det_a[a] == Approx(1.0 / 3.0).epsilon(1e-15));
      CHECK(h.ass_a[a] == 0.5);
      CHECK(h.loc_a[a] == 1.0);
      CHECK(h.hota[a] == Approx(std::sqrt(1.0 / 6.0)).epsilon(1e-15));
    }
  }
  const auto s = summary_fields(r);
  CHECK(s.at("HOTA") == Approx((12 * std::sqrt(0.5) + 7 * std::sqrt(1.0 / 6.0)) / 19).epsilon(1e-14));
  CHECK(s.at("HOTA(0)") == h.hota[0]);
  CHECK(s.at("CLR_TP") == 2);
  CHECK(s.at("IDSW") == 1);
  CHECK(s.at("MOTA") == 0.5);
  CHECK(s.at("MOTP") == Approx(0.8).epsilon(1e-15));
  CHECK(s.at("MT") == 1);
  CHECK(s.at("IDTP") == 1);
  CHECK(s.at("IDFN") == 1);
  CHECK(s.at("IDFP") == 1);
  CHECK(s.at("IDF1") == 0.5);
}

TEST_CASE("metrics reject inconsistent SequenceData and combine empty lists", "[eval-metrics]") {
  SequenceData seq = two_frame_sequence();
  seq.tracker_ids[1] = {2};
  CHECK_THROWS_AS(compute_hota(seq), std::invalid_argument);
  seq = two_frame_sequence();
  seq.similarity[0] = {{0, 1, 0.5}};  // column 1 outside the 1 x 1 matrix
  CHECK_THROWS_AS(compute_clear(seq), std::invalid_argument);
  seq = two_frame_sequence();
  seq.similarity[0] = {{0, 0, std::nan("")}};
  CHECK_THROWS_AS(compute_hota(seq), std::invalid_argument);
  seq = two_frame_sequence();
  seq.add_timestep({0}, {0, 1}, Eigen::RowVector2d(0.0, 0.25));
  seq.similarity[2].push_back(seq.similarity[2].front());  // not strictly ordered
  CHECK_THROWS_AS(compute_identity(seq), std::invalid_argument);
  seq = two_frame_sequence();
  seq.num_gt_dets = 3;
  CHECK_THROWS_AS(compute_identity(seq), std::invalid_argument);

  const MetricsResult none = combine_sequences(std::vector<MetricsResult>{});
  CHECK(none.hota.loc_a[0] == 1.0);
  CHECK(none.hota.hota[0] == 0.0);
  CHECK(none.clear.mota == 0.0);
  CHECK(none.identity.idf1 == 0.0);
}

TEST_CASE("numpy pairwise summation order", "[eval-metrics]") {
  std::vector<double> v(300);
  for (size_t i = 0; i < v.size(); ++i) v[i] = 1.0 / (1.0 + static_cast<double>(i));
  double naive = 0;
  for (double x : v) naive += x;
  CHECK(detail::numpy_sum(v.data(), 300) == Approx(naive).epsilon(1e-14));
  CHECK(detail::numpy_sum(v.data(), 0) == 0.0);
  CHECK(detail::numpy_sum(v.data(), 3) == (0.0 + v[0]) + v[1] + v[2]);
  // 9 values: 8 accumulators then the tail.
  const double e9 = ((v[0] + v[1]) + (v[2] + v[3])) + ((v[4] + v[5]) + (v[6] + v[7])) + v[8];
  CHECK(detail::numpy_sum(v.data(), 9) == e9);
}

TEST_CASE("sparse numpy sums equal the dense sums bit for bit", "[eval-metrics]") {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(0, 1);
  for (int trial = 0; trial < 300; ++trial) {
    const long long n = trial < 150 ? 1 + trial : 1 + static_cast<long long>(u(rng) * 30000);
    const double density = trial % 4 == 0 ? 0.9 : 0.05 + 0.3 * u(rng);
    std::vector<double> dense(static_cast<size_t>(n), 0.0), val;
    std::vector<long long> pos;
    for (long long i = 0; i < n; ++i)
      if (u(rng) < density) {
        dense[static_cast<size_t>(i)] = u(rng) * std::pow(10.0, std::floor(6 * u(rng)) - 3);
        pos.push_back(i);
        val.push_back(dense[static_cast<size_t>(i)]);
      }
    INFO("n " << n << " nonzeros " << pos.size());
    CHECK(detail::sparse_numpy_sum(pos.data(), val.data(), pos.size(), n) ==
          detail::numpy_sum(dense.data(), n));
  }
}

TEST_CASE("box_iou_sparse keeps exactly the positive entries of box_iou_matrix", "[eval-metrics]") {
  std::mt19937 rng(9);
  std::uniform_real_distribution<double> u(0, 1);
  for (int trial = 0; trial < 100; ++trial) {
    std::vector<Eigen::Vector4d> g(static_cast<size_t>(trial % 13)), t(static_cast<size_t>((trial * 5) % 17));
    auto random_box = [&] {  // some degenerate (zero-width) boxes
      return Eigen::Vector4d(100 * u(rng), 100 * u(rng), u(rng) < 0.1 ? 0.0 : 40 * u(rng), 40 * u(rng));
    };
    for (auto& b : g) b = random_box();
    for (auto& b : t)
      b = !g.empty() && u(rng) < 0.2 ? g[static_cast<size_t>(u(rng) * 0.99 * g.size())] : random_box();
    const Eigen::MatrixXd dense = box_iou_matrix(g, t);
    const SparseSimilarity sparse = box_iou_sparse(g, t);
    Eigen::MatrixXd rebuilt = Eigen::MatrixXd::Zero(dense.rows(), dense.cols());
    for (size_t k = 0; k < sparse.size(); ++k) {
      if (k > 0)
        CHECK(std::make_pair(sparse[k - 1].row, sparse[k - 1].col) <
              std::make_pair(sparse[k].row, sparse[k].col));
      CHECK(sparse[k].value > 0);
      rebuilt(sparse[k].row, sparse[k].col) = sparse[k].value;
    }
    CHECK(rebuilt == dense);  // bit-identical values, nothing positive left out
  }
}

TEST_CASE("golden cases equal official TrackEval per sequence and combined", "[eval-metrics]") {
  const std::vector<std::string> cases = golden_cases();
  REQUIRE(cases.size() >= 15);
  std::vector<MetricsResult> all;
  for (const std::string& name : cases) {
    const MetricsResult r = compute_metrics(load_case(name));
    CHECK(check_against(name, r, kEvalDir + name + "/expected.json") > 40);
    all.push_back(r);
  }
  check_against("COMBINED", combine_sequences(all), kEvalDir + "COMBINED/expected.json");
  if (std::getenv("DEPTHMOT_EVAL_REPORT"))
    std::cout << "[eval-metrics] max |C++ - TrackEval| over all golden fields: " << g_max_abs_diff << "\n";
  CHECK(g_max_abs_diff <= 1e-9);
}

TEST_CASE("TrackEval traps reproduced on the golden cases", "[eval-metrics]") {
  auto fields = [](const std::string& name) { return summary_fields(compute_metrics(load_case(name))); };
  // The continuity bonus keeps the previous match (1 pair) instead of the 2-pair matching at frames 2-3.
  const auto card = fields("max_iou_not_cardinality");
  CHECK(card.at("CLR_TP") == 3);
  CHECK(card.at("CLR_FP") == 2);
  // An IoU 1 ulp below 0.5 matches in CLEAR (>= 0.5 - eps) but not in Identity (>= 0.5): 3 frames.
  const auto thr = fields("iou_thresholds");
  CHECK(thr.at("IDTP") == thr.at("CLR_TP") - 3);
  // Frames without predictions keep the previous-frame state: the old pairing continues, no IDSW.
  CHECK(fields("frames_without_predictions").at("IDSW") == 0);
  // A gt row missing for one frame breaks continuity: one fragmentation.
  CHECK(fields("gt_missing_frame").at("Frag") == 1);
  // Sequence without gt: TrackEval's early return leaves MOTA at 0 (the combination recomputes it).
  const auto no_gt = fields("empty_gt");
  CHECK(no_gt.at("CLR_FP") == 6);
  CHECK(no_gt.at("MOTA") == 0.0);
  CHECK(combine_sequences(std::vector<ClearResult>{compute_clear(load_case("empty_gt"))}).mota == -6.0);
}

TEST_CASE("linear_sum_assignment covers the shapes the metrics hand it", "[eval-metrics]") {
  using depthmot::tracker::linear_sum_assignment;
  // Maximisation by negation, wide and tall, as CLEAR / HOTA / Identity call it.
  Eigen::MatrixXd wide(2, 3);
  wide << 0.9, 0.95, 0, 0, 0.9, 0.6;
  auto p = linear_sum_assignment(-wide);
  REQUIRE(p.size() == 2);
  CHECK(p[0] == std::make_pair(0, 0));
  CHECK(p[1] == std::make_pair(1, 1));
  const Eigen::MatrixXd tall = wide.transpose();
  p = linear_sum_assignment(-tall);
  REQUIRE(p.size() == 2);
  CHECK(p[0] == std::make_pair(0, 0));
  CHECK(p[1] == std::make_pair(1, 1));
  // All-zero scores still give min(r, c) pairs (the metrics then drop them by their score tests).
  CHECK(linear_sum_assignment(-Eigen::MatrixXd::Zero(3, 2)).size() == 2);
  CHECK(linear_sum_assignment(Eigen::MatrixXd::Zero(1, 4)).size() == 1);
  CHECK(linear_sum_assignment(Eigen::MatrixXd(0, 3)).empty());
  // The continuity bonus dominates: 1000 + 0.6 beats 0.9 + 0.9.
  Eigen::MatrixXd bonus(2, 2);
  bonus << 1000.6, 0.9, 0.9, 0;
  p = linear_sum_assignment(-bonus);
  CHECK(p[0] == std::make_pair(0, 0));
}
