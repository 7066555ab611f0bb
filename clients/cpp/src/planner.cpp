#include "trajplan/planner.hpp"

#include <array>
#include <cmath>
#include <utility>

namespace trajplan {

namespace {

// A plaintext channel without gRPC's 4 MB receive limit: the server bounds its replies itself (`max_samples`),
// and samples at a high rate over a long trajectory pass 4 MB.
std::shared_ptr<grpc::Channel> unbounded_channel(const std::string& target) {
  grpc::ChannelArguments arguments;
  arguments.SetMaxReceiveMessageSize(-1);
  return grpc::CreateCustomChannel(target, grpc::InsecureChannelCredentials(), arguments);
}

}  // namespace

std::string status_code_name(grpc::StatusCode code) {
  static const std::array<const char*, 17> names = {  // grpc::StatusCode's values 0 … 16, in order
      "OK", "CANCELLED", "UNKNOWN", "INVALID_ARGUMENT", "DEADLINE_EXCEEDED", "NOT_FOUND", "ALREADY_EXISTS",
      "PERMISSION_DENIED", "RESOURCE_EXHAUSTED", "FAILED_PRECONDITION", "ABORTED", "OUT_OF_RANGE", "UNIMPLEMENTED",
      "INTERNAL", "UNAVAILABLE", "DATA_LOSS", "UNAUTHENTICATED"};
  const auto index = static_cast<std::size_t>(code);
  return index < names.size() ? names[index] : "CODE_" + std::to_string(index);
}

PlanError::PlanError(grpc::StatusCode code, std::string message)
    : std::runtime_error(status_code_name(code) + ": " + message), code_(code), message_(std::move(message)) {}

Planner::Planner(const std::string& target, std::chrono::milliseconds deadline)
    : Planner(unbounded_channel(target), deadline) {}

Planner::Planner(std::shared_ptr<grpc::Channel> channel, std::chrono::milliseconds deadline)
    : stub_(v1::Planner::NewStub(std::move(channel))), deadline_(deadline) {}

v1::PlanResponse Planner::plan(const v1::PlanRequest& request) const { return plan(request, deadline_); }

v1::PlanResponse Planner::plan(const v1::PlanRequest& request, std::chrono::milliseconds deadline) const {
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + deadline);
  v1::PlanResponse response;
  const grpc::Status status = stub_->Plan(&context, request, &response);
  if (!status.ok()) {
    throw PlanError(status.error_code(), status.error_message());
  }
  return response;
}

BSpline trajectory(const v1::PlanResponse& response) {
  if (response.coefficients_size() == 0) throw std::invalid_argument("the response has no coefficients");
  const std::size_t dimension = static_cast<std::size_t>(response.coefficients(0).values_size());
  std::vector<double> coefficients;
  coefficients.reserve(static_cast<std::size_t>(response.coefficients_size()) * dimension);
  for (const v1::ControlPoint& point : response.coefficients()) {
    if (static_cast<std::size_t>(point.values_size()) != dimension) {
      throw std::invalid_argument("the response's control points differ in length");
    }
    coefficients.insert(coefficients.end(), point.values().begin(), point.values().end());
  }
  std::vector<double> knots(response.knots().begin(), response.knots().end());
  return BSpline(std::move(knots), std::move(coefficients), dimension, response.degree());
}

std::vector<double> sample_times(double duration_s, double rate_hz) {
  if (!(duration_s >= 0.0) || !(rate_hz > 0.0)) {
    throw std::invalid_argument("sample_times needs duration_s >= 0 and rate_hz > 0");
  }
  // The server's rule (docs/api.md, "The time grid"): t_k = k / rate for every k with t_k more than 1 ns before
  // T, then T itself (a grid point within 1 ns of T, or past it by rounding, is left out and T stands for it).
  constexpr double kMinSampleGapS = 1e-9;
  const auto count = static_cast<std::size_t>(std::floor(duration_s * rate_hz)) + 2;
  std::vector<double> times{0.0};
  for (std::size_t i = 1; i < count; ++i) {
    const double t = static_cast<double>(i) / rate_hz;
    if (t < duration_s - kMinSampleGapS) times.push_back(t);
  }
  times.push_back(duration_s);
  return times;
}

}  // namespace trajplan
