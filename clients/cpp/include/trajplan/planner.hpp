// A client of the trajplan.v1.Planner gRPC service: one blocking Plan call with a deadline, errors raised as
// PlanError with the gRPC code and the server's message, and the returned trajectory as a BSpline.
#pragma once

#include <chrono>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include <grpcpp/grpcpp.h>

#include "trajplan/bspline.hpp"
#include "trajplan/v1/planner.grpc.pb.h"

namespace trajplan {

// The name of a gRPC status code as the gRPC documentation spells it, e.g. "INVALID_ARGUMENT".
std::string status_code_name(grpc::StatusCode code);

// A Plan call that did not return a plan: the gRPC code and the server's message (for INVALID_ARGUMENT it begins
// with the field at fault, e.g. "waypoints[1]: …"). what() is "CODE: message".
class PlanError : public std::runtime_error {
 public:
  PlanError(grpc::StatusCode code, std::string message);
  grpc::StatusCode code() const { return code_; }
  const std::string& message() const { return message_; }

 private:
  grpc::StatusCode code_;
  std::string message_;
};

class Planner {
 public:
  // `target`: "host:port" of a trajplan server (plaintext, no limit on the reply's size); `deadline`: the
  // default for each call.
  explicit Planner(const std::string& target, std::chrono::milliseconds deadline = std::chrono::seconds(30));
  // Over a channel of the caller's (TLS, other channel arguments).
  Planner(std::shared_ptr<grpc::Channel> channel, std::chrono::milliseconds deadline);

  // Plans `request` within the default deadline. Throws PlanError for any status other than OK (e.g.
  // INVALID_ARGUMENT naming the field, DEADLINE_EXCEEDED, UNAVAILABLE when no server answers).
  v1::PlanResponse plan(const v1::PlanRequest& request) const;
  // The same within `deadline`, measured from this call.
  v1::PlanResponse plan(const v1::PlanRequest& request, std::chrono::milliseconds deadline) const;

 private:
  std::unique_ptr<v1::Planner::Stub> stub_;
  std::chrono::milliseconds deadline_;
};

// The returned trajectory: a clamped B-spline of the response's degree on [0, duration] [s] whose values are
// the K joint positions [rad]. Throws std::invalid_argument when the response's arrays do not fit together.
BSpline trajectory(const v1::PlanResponse& response);

// The times at which the server samples a trajectory of `duration_s` [s] at `rate_hz` [Hz]: i / rate_hz for every
// i with i / rate_hz more than 1 ns before duration_s, then duration_s itself (a sampled plan lasts a whole number
// of periods, so that is the last grid point up to rounding).
std::vector<double> sample_times(double duration_s, double rate_hz);

}  // namespace trajplan
