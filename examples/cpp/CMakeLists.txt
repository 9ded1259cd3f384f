# A C++ rig program on iceoryx2's C++ bindings: publishes wrenches onto nullstiff/<rig>/wrench.
# Not built by `./run test` (it needs the iceoryx2 C++ build); see README, "Your own rig program".
cmake_minimum_required(VERSION 3.22)
project(nullstiff_cpp_examples LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)

# The release the Rust side uses (schemas::layout::ICEORYX2_VERSION).
find_package(iceoryx2-cxx 0.10.0 REQUIRED)

add_executable(wrench_publisher wrench_publisher.cpp)
target_include_directories(wrench_publisher PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/../../include)
target_link_libraries(wrench_publisher iceoryx2-cxx::static-lib-cxx)
