// bspline_eval: the test suite's window on bspline.hpp. stdin: {"degree": p, "knots": [...], "coefficients":
// [[...], ...] (n × K), "t": [...], "derivatives": D}; stdout: {"values": [D + 1 arrays of (len(t) × K)]},
// derivative orders 0 … D at each t. A spline the header refuses: exit 2 and its message on stderr.
#include <iostream>
#include <stdexcept>
#include <vector>

#include <nlohmann/json.hpp>

#include "trajplan/bspline.hpp"

int main() {
  try {
    const nlohmann::json input = nlohmann::json::parse(std::cin);
    const auto rows = input.at("coefficients").get<std::vector<std::vector<double>>>();
    std::vector<double> coefficients;
    for (const auto& row : rows) coefficients.insert(coefficients.end(), row.begin(), row.end());
    const std::size_t dimension = rows.empty() ? 1 : rows.front().size();
    const trajplan::BSpline spline(input.at("knots").get<std::vector<double>>(), coefficients, dimension,
                                   input.at("degree").get<int>());
    nlohmann::json values = nlohmann::json::array();
    for (int derivative = 0; derivative <= input.at("derivatives").get<int>(); ++derivative) {
      nlohmann::json at_times = nlohmann::json::array();
      for (double t : input.at("t")) at_times.push_back(spline(t, derivative));
      values.push_back(std::move(at_times));
    }
    std::cout << nlohmann::json{{"values", values}}.dump() << '\n';
    return 0;
  } catch (const std::exception& error) {
    std::cerr << "bspline_eval: " << error.what() << '\n';
    return 2;
  }
}
