# The compiled backend (kernel.cpp) as a Python extension, built from the CMake package configs that the
# pin wheel (pinocchio) and the eigenpy wheel ship, against the installed wheels (ffsr_pin.kernel runs
# this on first use: cmake -S <here> -B <cache> -DCMAKE_PREFIX_PATH=<site-packages/cmeel.prefix>).
cmake_minimum_required(VERSION 3.22)
project(ffsr_kernel LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(Python REQUIRED COMPONENTS Interpreter Development.Module)
# pin 4.1's config asks for urdfdom_headers, which cmeel-urdfdom 6 merged into urdfdom and no longer ships
# as a package (only the URDF parser, which this module does not use, needs it): an empty stand-in.
find_package(urdfdom_headers QUIET)
if(NOT urdfdom_headers_FOUND)
  file(WRITE "${CMAKE_BINARY_DIR}/stand-in/urdfdom_headersConfig.cmake" "set(urdfdom_headers_FOUND TRUE)\n")
  set(urdfdom_headers_DIR "${CMAKE_BINARY_DIR}/stand-in")
endif()
find_package(pinocchio REQUIRED)  # pinocchio::pinocchio_default: headers, definitions, the C++ library
find_package(eigenpy REQUIRED)    # eigenpy::eigenpy: NumPy <-> Eigen and Boost.Python (the same as pin's)

Python_add_library(_ffsr_kernel MODULE WITH_SOABI kernel.cpp)
target_link_libraries(_ffsr_kernel PRIVATE pinocchio::pinocchio_default eigenpy::eigenpy)
set_target_properties(_ffsr_kernel PROPERTIES CXX_VISIBILITY_PRESET hidden
                      BUILD_RPATH_USE_ORIGIN OFF INSTALL_RPATH_USE_LINK_PATH ON)
