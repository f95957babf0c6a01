<?xml version="1.0"?>
<package format="3">
  <name>sqam</name>
  <version>0.1.0</version>
  <description>Whole-body motion planning and safety-critical control for aerial manipulators with superquadrics and proxies: a hard real-time C++17 core (dynamics, thrust allocation, DOB inner loop, SQ-proxy HOCBF, dense QP).</description>
  <maintainer email="sqam@example.org">sqam developers</maintainer>
  <license>BSD-3-Clause</license>

  <buildtool_depend>cmake</buildtool_depend>
  <depend>eigen</depend>
  <test_depend>doctest</test_depend>

  <export>
    <build_type>cmake</build_type>
  </export>
</package>
