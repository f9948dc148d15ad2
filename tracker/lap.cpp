#include "tracker/lap.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <stdexcept>
#include <string>

namespace depthmot::tracker {

namespace {

// Shortest-augmenting-path Hungarian with potentials (O(n^2 m)) on a finite n x m matrix, n <= m.
// Returns row -> column.
std::vector<int> solve_rows_le_cols(const Eigen::MatrixXd& c) {
  const int n = static_cast<int>(c.rows()), m = static_cast<int>(c.cols());
  const double inf = std::numeric_limits<double>::infinity();
  // 1-based with a virtual column 0, as in the textbook formulation.
  std::vector<double> u(n + 1, 0.0), v(m + 1, 0.0), minv(m + 1);
  std::vector<int> p(m + 1, 0), way(m + 1, 0);
  std::vector<char> used(m + 1);
  for (int i = 1; i <= n; ++i) {
    p[0] = i;
    int j0 = 0;
    std::fill(minv.begin(), minv.end(), inf);
    std::fill(used.begin(), used.end(), 0);
    do {
      used[j0] = 1;
      const int i0 = p[j0];
      double delta = inf;
      int j1 = -1;
      for (int j = 1; j <= m; ++j) {
        if (used[j]) continue;
        const double cur = c(i0 - 1, j - 1) - u[i0] - v[j];
        if (cur < minv[j]) {
          minv[j] = cur;
          way[j] = j0;
        }
        if (minv[j] < delta) {
          delta = minv[j];
          j1 = j;
        }
      }
      for (int j = 0; j <= m; ++j) {
        if (used[j]) {
          u[p[j]] += delta;
          v[j] -= delta;
        } else {
          minv[j] -= delta;
        }
      }
      j0 = j1;
    } while (p[j0] != 0);
    do {
      const int j1 = way[j0];
      p[j0] = p[j1];
      j0 = j1;
    } while (j0 != 0);
  }
  std::vector<int> row_to_col(n, -1);
  for (int j = 1; j <= m; ++j)
    if (p[j] != 0) row_to_col[p[j] - 1] = j - 1;
  return row_to_col;
}

void check_entries(const Eigen::Ref<const Eigen::MatrixXd>& cost, const char* op) {
  // A branch-free scan first (column-major order); the position is looked up only on failure.
  bool bad = false;
  for (Eigen::Index j = 0; j < cost.cols(); ++j)
    for (Eigen::Index i = 0; i < cost.rows(); ++i) {
      const double v = cost(i, j);
      bad |= !(v > -std::numeric_limits<double>::infinity());
    }
  if (!bad) return;
  for (Eigen::Index i = 0; i < cost.rows(); ++i)
    for (Eigen::Index j = 0; j < cost.cols(); ++j) {
      const double v = cost(i, j);
      if (std::isnan(v) || v == -std::numeric_limits<double>::infinity())
        throw std::invalid_argument(std::string("[") + op +
                                    "] expected entries that are finite or +inf, got " + std::to_string(v) +
                                    " at (" + std::to_string(i) + ", " + std::to_string(j) + ")");
    }
}

}  // namespace

std::vector<std::pair<int, int>> linear_sum_assignment(const Eigen::MatrixXd& cost) {
  check_entries(cost, "linear_sum_assignment");
  if (!cost.allFinite())
    throw std::invalid_argument("[linear_sum_assignment] expected finite entries, got +inf");
  std::vector<std::pair<int, int>> out;
  if (cost.size() == 0) return out;
  if (cost.rows() <= cost.cols()) {
    const std::vector<int> x = solve_rows_le_cols(cost);
    for (int i = 0; i < static_cast<int>(x.size()); ++i) out.emplace_back(i, x[i]);
  } else {
    const Eigen::MatrixXd t = cost.transpose();
    const std::vector<int> x = solve_rows_le_cols(t);
    for (int j = 0; j < static_cast<int>(x.size()); ++j) out.emplace_back(x[j], j);
    std::sort(out.begin(), out.end());
  }
  return out;
}

LapResult lapjv(const Eigen::Ref<const Eigen::MatrixXd>& cost, double cost_limit, bool extend_cost) {
  check_entries(cost, "lapjv");
  if (std::isnan(cost_limit)) throw std::invalid_argument("[lapjv] expected a cost_limit, got NaN");
  const int r = static_cast<int>(cost.rows()), c = static_cast<int>(cost.cols());
  if (r != c && !extend_cost)
    throw std::invalid_argument("[lapjv] expected a square matrix or extend_cost, got " + std::to_string(r) +
                                " x " + std::to_string(c));
  LapResult res;
  res.x.assign(r, -1);
  res.y.assign(c, -1);
  if (r == 0 || c == 0) return res;

  if (cost_limit < std::numeric_limits<double>::infinity()) {
    // lap's embedding: [[C, L/2], [L/2, 0]] of size (r+c). Entries above the limit (and +inf) can never be
    // part of an optimum (unmatching such a pair saves c - L > 0), so the problem splits into the connected
    // components of the bipartite graph of the pairs with c <= L, each solved exactly on its own embedding:
    // the same optimum in O(r c) plus tiny solves, instead of O((r + c)^3) (tracker costs give components
    // of mostly one track and one detection). Inside a component, entries above the limit are replaced by
    // a finite value above it to keep the potentials well conditioned.
    double above = cost_limit + std::max(1.0, std::abs(cost_limit));
    if (!std::isfinite(above)) above = std::numeric_limits<double>::max();
    const int n = r + c;  // nodes: rows 0..r-1, columns r..n-1
    std::vector<int> parent(n);
    for (int k = 0; k < n; ++k) parent[k] = k;
    auto find = [&parent](int k) {
      while (parent[k] != k) k = parent[k] = parent[parent[k]];
      return k;
    };
    for (int j = 0; j < c; ++j)
      for (int i = 0; i < r; ++i)
        if (cost(i, j) <= cost_limit) parent[find(i)] = find(r + j);
    // Members of each component as ascending linked lists (head per root, next per node).
    std::vector<int> head(n, -1), next(n, -1), tail(n, -1);
    for (int k = 0; k < n; ++k) {
      const int root = find(k);
      (tail[root] < 0 ? head[root] : next[tail[root]]) = k;
      tail[root] = k;
    }
    std::vector<int> rows, cols;
    for (int root = 0; root < n; ++root) {
      if (head[root] < 0) continue;
      rows.clear();
      cols.clear();
      for (int k = head[root]; k >= 0; k = next[k]) (k < r ? rows : cols).push_back(k < r ? k : k - r);
      if (rows.empty() || cols.empty()) continue;  // no candidate pair: stays unassigned
      const int nr = static_cast<int>(rows.size()), nc = static_cast<int>(cols.size());
      if (nr == 1 && nc == 1) {  // one pair: matched iff it beats leaving both unassigned
        if (cost(rows[0], cols[0]) < cost_limit) {
          res.x[rows[0]] = cols[0];
          res.y[cols[0]] = rows[0];
        }
        continue;
      }
      Eigen::MatrixXd ext = Eigen::MatrixXd::Constant(nr + nc, nr + nc, cost_limit / 2);
      ext.bottomRightCorner(nc, nr).setZero();
      for (int a = 0; a < nr; ++a)
        for (int b = 0; b < nc; ++b) {
          const double v = cost(rows[a], cols[b]);
          ext(a, b) = v > cost_limit ? above : v;
        }
      const std::vector<int> x = solve_rows_le_cols(ext);
      for (int a = 0; a < nr; ++a)
        if (x[a] < nc) {
          res.x[rows[a]] = cols[x[a]];
          res.y[cols[x[a]]] = rows[a];
        }
    }
  } else {
    // Unlimited: optimal complete rectangular assignment. +inf entries are replaced by a value larger than
    // any sum of finite entries (so they are used only when unavoidable) and reported as unassigned.
    double big = 1.0;
    for (int i = 0; i < r; ++i)
      for (int j = 0; j < c; ++j)
        if (std::isfinite(cost(i, j))) big += std::abs(cost(i, j));
    big *= 2.0 * (std::min(r, c) + 1);
    Eigen::MatrixXd fin = cost.unaryExpr([big](double v) { return std::isfinite(v) ? v : big; });
    for (const auto& [i, j] : linear_sum_assignment(fin)) {
      if (!std::isfinite(cost(i, j))) continue;
      res.x[i] = j;
      res.y[j] = i;
    }
  }
  for (int i = 0; i < r; ++i)
    if (res.x[i] >= 0) res.cost += cost(i, res.x[i]);
  return res;
}

Assignment linear_assignment(const Eigen::Ref<const Eigen::MatrixXd>& cost, double thresh) {
  Assignment out;
  const LapResult lr = lapjv(cost, thresh, true);
  for (int i = 0; i < static_cast<int>(lr.x.size()); ++i) {
    if (lr.x[i] >= 0)
      out.matches.emplace_back(i, lr.x[i]);
    else
      out.unmatched_rows.push_back(i);
  }
  for (int j = 0; j < static_cast<int>(lr.y.size()); ++j)
    if (lr.y[j] < 0) out.unmatched_cols.push_back(j);
  return out;
}

std::vector<std::pair<int, int>> max_weight_matching(const Eigen::Ref<const Eigen::MatrixXd>& w) {
  std::vector<WeightedEdge> edges;
  for (Eigen::Index i = 0; i < w.rows(); ++i)
    for (Eigen::Index j = 0; j < w.cols(); ++j) {
      const double v = w(i, j);
      if (std::isnan(v))
        throw std::invalid_argument("[max_weight_matching] expected numbers, got NaN at (" +
                                    std::to_string(i) + ", " + std::to_string(j) + ")");
      if (v > 0) edges.push_back({static_cast<int>(i), static_cast<int>(j), v});
    }
  return max_weight_matching(static_cast<int>(w.rows()), static_cast<int>(w.cols()), edges);
}

std::vector<std::pair<int, int>> max_weight_matching(int r, int c, const std::vector<WeightedEdge>& edges) {
  std::vector<std::pair<int, int>> out;
  if (r < 0 || c < 0)
    throw std::invalid_argument("[max_weight_matching] expected a non-negative size, got " +
                                std::to_string(r) + " x " + std::to_string(c));
  const int n = r + c;  // nodes: rows 0..r-1, columns r..n-1
  thread_local std::vector<int> parent, start, fill, node_count, nodes, local;
  thread_local std::vector<WeightedEdge> grouped;
  parent.resize(static_cast<size_t>(n));
  for (int k = 0; k < n; ++k) parent[static_cast<size_t>(k)] = k;
  auto find = [](int k) {
    while (parent[static_cast<size_t>(k)] != k)
      k = parent[static_cast<size_t>(k)] = parent[static_cast<size_t>(parent[static_cast<size_t>(k)])];
    return k;
  };
  size_t positive = 0;
  for (const WeightedEdge& e : edges) {
    if (e.row < 0 || e.row >= r || e.col < 0 || e.col >= c)
      throw std::invalid_argument("[max_weight_matching] expected edges inside " + std::to_string(r) + " x " +
                                  std::to_string(c) + ", got (" + std::to_string(e.row) + ", " +
                                  std::to_string(e.col) + ")");
    if (std::isnan(e.weight))
      throw std::invalid_argument("[max_weight_matching] expected numbers, got NaN at (" +
                                  std::to_string(e.row) + ", " + std::to_string(e.col) + ")");
    if (e.weight > 0) {
      parent[static_cast<size_t>(find(e.row))] = find(r + e.col);
      ++positive;
    }
  }
  if (positive == 0) return out;
  // Edges per component (counting sort by root); a component with one edge is matched directly.
  start.assign(static_cast<size_t>(n) + 1, 0);
  for (const WeightedEdge& e : edges)
    if (e.weight > 0) ++start[static_cast<size_t>(find(e.row)) + 1];
  for (size_t k = 1; k < start.size(); ++k) start[k] += start[k - 1];
  fill.assign(start.begin(), start.end());
  grouped.resize(positive);
  for (const WeightedEdge& e : edges)
    if (e.weight > 0) grouped[static_cast<size_t>(fill[static_cast<size_t>(find(e.row))]++)] = e;
  // Every node of a component with several edges, grouped by root, rows before columns, each ascending
  // (the order the dense solve of a component sees, which fixes its choice among tied optima).
  auto edges_of = [](int root) {
    return start[static_cast<size_t>(root) + 1] - start[static_cast<size_t>(root)];
  };
  node_count.assign(static_cast<size_t>(n) + 1, 0);
  for (int k = 0; k < n; ++k)
    if (edges_of(find(k)) >= 2) ++node_count[static_cast<size_t>(find(k)) + 1];
  for (size_t k = 1; k < node_count.size(); ++k) node_count[k] += node_count[k - 1];
  fill.assign(node_count.begin(), node_count.end());
  nodes.resize(static_cast<size_t>(node_count.back()));
  local.resize(static_cast<size_t>(n));
  for (int k = 0; k < n; ++k) {
    const int root = find(k);
    if (edges_of(root) < 2) continue;
    nodes[static_cast<size_t>(fill[static_cast<size_t>(root)]++)] = k;
  }
  for (int root = 0; root < n; ++root) {
    const int eb = start[static_cast<size_t>(root)], ee = start[static_cast<size_t>(root) + 1];
    if (ee - eb == 1) {
      const WeightedEdge& e = grouped[static_cast<size_t>(eb)];
      out.emplace_back(e.row, e.col);
    }
    if (ee - eb < 2) continue;
    const int nb = node_count[static_cast<size_t>(root)], ne = node_count[static_cast<size_t>(root) + 1];
    int nr = 0, nc = 0;
    for (int q = nb; q < ne; ++q) {
      const int k = nodes[static_cast<size_t>(q)];
      local[static_cast<size_t>(k)] = k < r ? nr++ : nc++;
    }
    Eigen::MatrixXd neg = Eigen::MatrixXd::Zero(nr, nc);
    for (int q = eb; q < ee; ++q) {
      const WeightedEdge& e = grouped[static_cast<size_t>(q)];
      neg(local[static_cast<size_t>(e.row)], local[static_cast<size_t>(r + e.col)]) = -e.weight;
    }
    for (const auto& [a, b] : linear_sum_assignment(neg))
      if (neg(a, b) < 0)
        out.emplace_back(nodes[static_cast<size_t>(nb + a)], nodes[static_cast<size_t>(nb + nr + b)] - r);
  }
  std::sort(out.begin(), out.end());
  return out;
}

double brute_force_assignment_objective(const Eigen::MatrixXd& cost, double cost_limit) {
  const int r = static_cast<int>(cost.rows()), c = static_cast<int>(cost.cols());
  if (r > 8 || c > 8)
    throw std::invalid_argument("[brute_force_assignment_objective] expected at most 8 x 8, got " +
                                std::to_string(r) + " x " + std::to_string(c));
  const bool limited = cost_limit < std::numeric_limits<double>::infinity();
  const int need = limited ? 0 : std::min(r, c);
  double best = std::numeric_limits<double>::infinity();
  std::vector<char> col_used(c, 0);
  // Depth-first over rows: each row is left unmatched (limited case only) or matched to a free column.
  std::function<void(int, int, double)> rec = [&](int i, int matched, double acc) {
    if (matched + (r - i) < need) return;
    if (i == r) {
      best = std::min(best, acc);
      return;
    }
    rec(i + 1, matched, acc);
    for (int j = 0; j < c; ++j) {
      if (col_used[j]) continue;
      col_used[j] = 1;
      rec(i + 1, matched + 1, acc + (limited ? cost(i, j) - cost_limit : cost(i, j)));
      col_used[j] = 0;
    }
  };
  rec(0, 0, 0.0);
  return r == 0 || c == 0 ? 0.0 : best;
}

}  // namespace depthmot::tracker
