# The trajplan C++ client: C++ code generated from proto/trajplan/v1/planner.proto, the `trajplan_client`
# library (Planner, PlanError, the header-only BSpline), the `trajplan_plan` example and `bspline_eval`, a tool
# of the test suite. Needs Debian's cmake g++ pkg-config libgrpc++-dev protobuf-compiler-grpc libprotobuf-dev
# protobuf-compiler nlohmann-json3-dev.
cmake_minimum_required(VERSION 3.16)
project(trajplan_client LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(Protobuf REQUIRED)      # CMake's FindProtobuf: libprotobuf-dev, protobuf-compiler
find_package(gRPC CONFIG REQUIRED)   # gRPCConfig.cmake of libgrpc++-dev; grpc_cpp_plugin: protobuf-compiler-grpc
find_package(nlohmann_json 3 REQUIRED)

set(PROTO_ROOT "${CMAKE_CURRENT_SOURCE_DIR}/../../proto")
set(PROTO_FILE "${PROTO_ROOT}/trajplan/v1/planner.proto")
set(GENERATED_DIR "${CMAKE_CURRENT_BINARY_DIR}/generated")
set(GENERATED
    "${GENERATED_DIR}/trajplan/v1/planner.pb.cc" "${GENERATED_DIR}/trajplan/v1/planner.pb.h"
    "${GENERATED_DIR}/trajplan/v1/planner.grpc.pb.cc" "${GENERATED_DIR}/trajplan/v1/planner.grpc.pb.h")
file(MAKE_DIRECTORY "${GENERATED_DIR}")
add_custom_command(
  OUTPUT ${GENERATED}
  COMMAND protobuf::protoc
          --proto_path=${PROTO_ROOT} --cpp_out=${GENERATED_DIR} --grpc_out=${GENERATED_DIR}
          --plugin=protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin> ${PROTO_FILE}
  DEPENDS ${PROTO_FILE}
  COMMENT "protoc + grpc_cpp_plugin: trajplan/v1/planner.proto")

add_library(trajplan_client src/planner.cpp ${GENERATED})
target_include_directories(trajplan_client PUBLIC include "${GENERATED_DIR}")
target_link_libraries(trajplan_client PUBLIC gRPC::grpc++ protobuf::libprotobuf)

add_executable(trajplan_plan examples/trajplan_plan.cpp examples/rest_json.cpp)
target_link_libraries(trajplan_plan PRIVATE trajplan_client nlohmann_json::nlohmann_json)

add_executable(bspline_eval tests/bspline_eval.cpp)
target_include_directories(bspline_eval PRIVATE include)
target_link_libraries(bspline_eval PRIVATE nlohmann_json::nlohmann_json)

foreach(target trajplan_client trajplan_plan bspline_eval)
  target_compile_options(${target} PRIVATE -Wall -Wextra)
endforeach()
