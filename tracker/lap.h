#pragma once
// Linear assignment with the semantics of the `lap` package as used by the trackers (trackers.md 0.3).
#include <Eigen/Core>
#include <limits>
#include <utility>
#include <vector>

namespace depthmot::tracker {

struct LapResult {
  std::vector<int> x;  // row -> assigned column, or -1
  std::vector<int> y;  // column -> assigned row, or -1
  double cost = 0;     // sum of cost(i, x[i]) over assigned rows (original matrix entries)
};

// Same semantics as `lap.lapjv(cost, extend_cost, cost_limit)` for an r x c matrix:
// * finite cost_limit: the matrix is embedded in an (r+c) x (r+c) one, top-left = cost, top-right and
//   bottom-left = cost_limit / 2, bottom-right = 0, and that square problem is solved exactly. The
//   returned matching therefore minimises sum(cost_ij - cost_limit) over matched pairs: only entries
//   < cost_limit are ever matched and the limit acts inside the optimisation (not a post-filter).
// * cost_limit = +inf: with extend_cost the matrix is zero-padded to max(r, c) square (= the optimal
//   rectangular assignment, every row or every column assigned); without it r must equal c.
// Entries may be +inf (never matched when the limit is finite; with an infinite limit, +inf entries are
// avoided whenever possible and pairs left on them are reported as unassigned). NaN / -inf throw.
// Ties (entries equal to the limit, equal-cost optima) are resolved by this solver's internals, which
// differ from lap's JV; as in the spec they are undefined. Empty matrices give all -1.
LapResult lapjv(const Eigen::Ref<const Eigen::MatrixXd>& cost,
                double cost_limit = std::numeric_limits<double>::infinity(), bool extend_cost = true);

struct Assignment {
  std::vector<std::pair<int, int>> matches;  // (row, col), ascending row
  std::vector<int> unmatched_rows;           // ascending
  std::vector<int> unmatched_cols;           // ascending
};

// ByteTrack / BoT-SORT / SparseTrack / DepthMOT matching.linear_assignment(cost, thresh):
// lapjv(cost, cost_limit = thresh, extend_cost = true); matched pairs all have cost < thresh.
Assignment linear_assignment(const Eigen::Ref<const Eigen::MatrixXd>& cost, double thresh);

// Exact minimum-cost rectangular assignment (scipy.optimize.linear_sum_assignment semantics: min(r, c)
// pairs, ascending row), finite entries only. Used by the SORT family and as the square LAP core.
std::vector<std::pair<int, int>> linear_sum_assignment(const Eigen::MatrixXd& cost);

// A maximum-weight matching using only entries > 0: (row, col) pairs, ascending row. The same total as
// scipy's linear_sum_assignment(-w) with its zero-weight pairs dropped (which is how the evaluation metrics
// use it), computed per connected component of the positive entries, so sparse weights (IoU scores) cost
// about one pass over the matrix. Among equal-weight optima the choice is this solver's. NaN throws.
std::vector<std::pair<int, int>> max_weight_matching(const Eigen::Ref<const Eigen::MatrixXd>& w);

// One entry of a sparse weight matrix.
struct WeightedEdge {
  int row = 0, col = 0;
  double weight = 0;
};

// The same matching (same pairs, same tie choices) for a rows x cols matrix given by its entries: at most
// one edge per (row, col), absent entries are 0, edges with weight <= 0 are ignored. Costs
// O(rows + cols + edges) plus the dense solves of the components with more than one edge. Throws on NaN
// weights and positions out of range.
std::vector<std::pair<int, int>> max_weight_matching(int rows, int cols,
                                                     const std::vector<WeightedEdge>& edges);

// Brute-force reference for tests (r, c <= 8): the minimum of sum(cost_ij - cost_limit) over all partial
// matchings (cost_limit finite), or the minimum total cost of a complete min(r, c) matching (infinite).
double brute_force_assignment_objective(const Eigen::MatrixXd& cost, double cost_limit);

}  // namespace depthmot::tracker
