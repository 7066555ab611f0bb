// A clamped B-spline of any degree with values in R^K, evaluated with de Boor's algorithm (value and every
// derivative). Header-only; the standard library is its only dependency.
#pragma once

#include <algorithm>
#include <cstddef>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace trajplan {

class BSpline {
 public:
  // knots: (n + degree + 1,) non-decreasing, the first and the last each repeated degree + 1 times [s];
  // coefficients: (n × dimension) row-major, row j = control point j [value units]. Throws
  // std::invalid_argument naming what is wrong.
  BSpline(std::vector<double> knots, std::vector<double> coefficients, std::size_t dimension, int degree)
      : knots_(std::move(knots)), coefficients_(std::move(coefficients)), dimension_(dimension), degree_(degree) {
    validate();
  }

  int degree() const { return degree_; }
  std::size_t dimension() const { return dimension_; }
  std::size_t size() const { return coefficients_.size() / dimension_; }  // n, the number of control points
  double start() const { return knots_.front(); }
  double end() const { return knots_.back(); }

  // The derivative of order `derivative` (0: the value) at t in [start(), end()]: (dimension,) values
  // [value units / s^derivative]; zero above the degree. t = end() is evaluated on the last span, as its
  // left limit. Throws std::out_of_range outside [start(), end()] and std::invalid_argument for derivative < 0.
  std::vector<double> operator()(double t, int derivative = 0) const {
    if (!(t >= start() && t <= end())) {
      throw std::out_of_range("t = " + std::to_string(t) + " is outside the knot range [" +
                              std::to_string(start()) + ", " + std::to_string(end()) + "]");
    }
    if (derivative < 0) throw std::invalid_argument("derivative must be >= 0");
    if (derivative > degree_) return std::vector<double>(dimension_, 0.0);
    const std::size_t k = span(t);
    std::vector<double> local = local_points(k);
    differentiate(local, k, derivative);
    de_boor(local, k, t, derivative);
    const std::size_t last = static_cast<std::size_t>(degree_) * dimension_;
    return std::vector<double>(local.begin() + static_cast<std::ptrdiff_t>(last), local.end());
  }

 private:
  std::vector<double> knots_;
  std::vector<double> coefficients_;
  std::size_t dimension_;
  int degree_;

  void validate() const {
    if (degree_ < 0) throw std::invalid_argument("degree must be >= 0");
    if (dimension_ == 0) throw std::invalid_argument("dimension must be >= 1");
    if (coefficients_.size() % dimension_ != 0) {
      throw std::invalid_argument("coefficients: " + std::to_string(coefficients_.size()) +
                                  " values are not rows of dimension " + std::to_string(dimension_));
    }
    const std::size_t n = size(), p = static_cast<std::size_t>(degree_);
    if (n < p + 1) throw std::invalid_argument("coefficients: a degree-p spline needs at least p + 1 rows");
    if (knots_.size() != n + p + 1) {
      throw std::invalid_argument("knots: " + std::to_string(knots_.size()) + " given, n + degree + 1 = " +
                                  std::to_string(n + p + 1) + " needed");
    }
    if (!std::is_sorted(knots_.begin(), knots_.end())) throw std::invalid_argument("knots must be non-decreasing");
    if (knots_[p] != knots_.front() || knots_[n] != knots_.back() || !(knots_[n - 1] < knots_[n])) {
      throw std::invalid_argument("knots must be clamped: the first and the last knot repeated degree + 1 times");
    }
  }

  // The span k in [degree, n - 1] with knots[k] <= t < knots[k + 1] (the last non-empty span at t = end()).
  std::size_t span(double t) const {
    const std::size_t p = static_cast<std::size_t>(degree_), n = size();
    const auto first = knots_.begin() + static_cast<std::ptrdiff_t>(p);
    const auto past = knots_.begin() + static_cast<std::ptrdiff_t>(n);  // knots[n] = end(), never a span start
    return static_cast<std::size_t>(std::upper_bound(first, past, t) - knots_.begin()) - 1;
  }

  // The degree + 1 control points that act on span k: rows k - degree … k, ((degree + 1) × dimension).
  std::vector<double> local_points(std::size_t k) const {
    const std::size_t first = (k - static_cast<std::size_t>(degree_)) * dimension_;
    const std::size_t count = (static_cast<std::size_t>(degree_) + 1) * dimension_;
    const auto begin = coefficients_.begin() + static_cast<std::ptrdiff_t>(first);
    return std::vector<double>(begin, begin + static_cast<std::ptrdiff_t>(count));
  }

  // Replaces local rows r … degree by the control points of the derivative of order r on span k:
  // Q_i = (p - s + 1) (Q_i - Q_{i-1}) / (t_{i+p-s+1} - t_i), for s = 1 … r.
  void differentiate(std::vector<double>& local, std::size_t k, int order) const {
    const int p = degree_;
    for (int s = 1; s <= order; ++s) {
      for (int j = p; j >= s; --j) {
        const std::size_t i = k + static_cast<std::size_t>(j) - static_cast<std::size_t>(p);
        const double scale = (p - s + 1) / (knots_[i + static_cast<std::size_t>(p - s + 1)] - knots_[i]);
        double* row = local.data() + static_cast<std::size_t>(j) * dimension_;
        const double* previous = row - dimension_;
        for (std::size_t c = 0; c < dimension_; ++c) row[c] = scale * (row[c] - previous[c]);
      }
    }
  }

  // de Boor's recursion on rows `order` … degree (a spline of degree p - order on span k); the value ends in
  // the last row.
  void de_boor(std::vector<double>& local, std::size_t k, double t, int order) const {
    const int p = degree_, q = degree_ - order;
    for (int s = 1; s <= q; ++s) {
      for (int j = p; j >= order + s; --j) {
        const std::size_t i = k + static_cast<std::size_t>(j) - static_cast<std::size_t>(p);
        const double alpha = (t - knots_[i]) / (knots_[i + static_cast<std::size_t>(q + 1 - s)] - knots_[i]);
        double* row = local.data() + static_cast<std::size_t>(j) * dimension_;
        const double* previous = row - dimension_;
        for (std::size_t c = 0; c < dimension_; ++c) row[c] = (1.0 - alpha) * previous[c] + alpha * row[c];
      }
    }
  }
};

}  // namespace trajplan
