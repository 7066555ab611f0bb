// trajplan_plan: plans one request over gRPC, evaluates the returned B-spline itself with de Boor at the
// server's sample times and prints both, so the two can be compared.
//
//   trajplan_plan [--target HOST:PORT] [--deadline-ms MS] REQUEST.json|-
//
// REQUEST is a plan request in the REST / CLI JSON shape (`trajplan plan` reads the same file); without
// `sample_rate_hz` it is sampled at 1000 Hz. stdout: {"response": the server's response (its own samples in
// "samples"), "samples": this program's samples at the same times}: t (N,) [s] and position, velocity,
// acceleration, jerk (N × K) [rad, rad/s, rad/s², rad/s³]. Exit status 0; 1 when the call fails (stderr:
// "trajplan_plan: CODE: message"); 2 for a bad command line or request file.
#include <chrono>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <stdexcept>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "rest_json.hpp"
#include "trajplan/planner.hpp"

namespace {

constexpr double kDefaultRateHz = 1000.0;

struct Options {
  std::string target = "localhost:50051";
  std::chrono::milliseconds deadline{30000};
  std::string request_path;
};

class UsageError : public std::invalid_argument {  // the command line
  using std::invalid_argument::invalid_argument;
};

class RequestError : public std::invalid_argument {  // the request file
  using std::invalid_argument::invalid_argument;
};

long long positive_integer(const std::string& text, const std::string& option) {
  std::size_t used = 0;
  long long value = 0;
  try {
    value = std::stoll(text, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used != text.size() || value <= 0) throw UsageError(option + " needs a positive integer, not " + text);
  return value;
}

Options parse_options(int argc, char** argv) {
  Options options;
  for (int i = 1; i < argc; ++i) {
    const std::string argument = argv[i];
    const bool has_value = i + 1 < argc;
    if (argument == "--target" && has_value) {
      options.target = argv[++i];
    } else if (argument == "--deadline-ms" && has_value) {
      options.deadline = std::chrono::milliseconds(positive_integer(argv[++i], argument));
    } else if (options.request_path.empty() && (argument == "-" || argument.rfind("--", 0) != 0)) {
      options.request_path = argument;
    } else {
      throw UsageError("unexpected argument " + argument);
    }
  }
  if (options.request_path.empty()) throw UsageError("no request file given");
  return options;
}

trajplan::v1::PlanRequest read_request(const std::string& path) {
  nlohmann::json document;
  try {
    if (path == "-") {
      document = nlohmann::json::parse(std::cin);
    } else {
      std::ifstream file(path);
      if (!file) throw RequestError("cannot read " + path);
      document = nlohmann::json::parse(file);
    }
  } catch (const nlohmann::json::parse_error& error) {
    throw RequestError(path + " is not JSON: " + error.what());
  }
  trajplan::v1::PlanRequest request;
  try {
    trajplan::rest_json::parse(document, request);
  } catch (const std::invalid_argument& error) {
    throw RequestError(path + ": " + error.what());
  }
  if (!request.has_sample_rate_hz()) request.set_sample_rate_hz(kDefaultRateHz);
  return request;
}

// The trajectory's position … jerk at the server's sample times, evaluated here.
nlohmann::json evaluate_samples(const trajplan::BSpline& spline, double rate_hz) {
  const std::vector<double> times = trajplan::sample_times(spline.end(), rate_hz);
  const char* names[] = {"position", "velocity", "acceleration", "jerk"};
  nlohmann::json samples = {{"t", times}};
  for (int derivative = 0; derivative < 4; ++derivative) {
    nlohmann::json rows = nlohmann::json::array();
    for (double t : times) rows.push_back(spline(t, derivative));
    samples[names[derivative]] = std::move(rows);
  }
  return samples;
}

int run(const Options& options) {
  const trajplan::v1::PlanRequest request = read_request(options.request_path);
  const trajplan::Planner planner(options.target, options.deadline);
  const trajplan::v1::PlanResponse response = planner.plan(request);
  const nlohmann::json output = {
      {"response", trajplan::rest_json::print(response)},
      {"samples", evaluate_samples(trajplan::trajectory(response), request.sample_rate_hz())},
  };
  std::cout << output.dump() << '\n';
  return EXIT_SUCCESS;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    return run(parse_options(argc, argv));
  } catch (const trajplan::PlanError& error) {
    std::cerr << "trajplan_plan: " << error.what() << '\n';
    return 1;
  } catch (const UsageError& error) {
    std::cerr << "trajplan_plan: " << error.what() << "\nusage: trajplan_plan [--target HOST:PORT] "
              << "[--deadline-ms MS] REQUEST.json|-\n";
    return 2;
  } catch (const RequestError& error) {
    std::cerr << "trajplan_plan: " << error.what() << '\n';
    return 2;
  } catch (const std::exception& error) {
    std::cerr << "trajplan_plan: " << error.what() << '\n';
    return 1;
  }
}
