cmake_minimum_required(VERSION 3.8)
project(weld_msgs)

find_package(ament_cmake REQUIRED)
find_package(ament_cmake_python REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(trajectory_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/SeamPath.msg"
  "msg/JointPath.msg"
  "msg/WeldTrajectory.msg"
  "msg/TorchState.msg"
  "msg/ExecutionState.msg"
  "msg/TrackingCorrection.msg"
  DEPENDENCIES builtin_interfaces std_msgs geometry_msgs trajectory_msgs
)

# The topic and QoS contract (python/qos.py), the header-stamp peek into serialised messages
# (python/cdr.py), the welding set-points a WeldTrajectory may carry (python/set_points.py) and
# the reasons of a tracked seam that was not found (python/tracking.py)
# are installed beside the generated Python modules, as weld_msgs.qos, weld_msgs.cdr,
# weld_msgs.set_points and weld_msgs.tracking, so every node imports them from the package
# that owns the types.
install(FILES python/qos.py python/cdr.py python/set_points.py python/tracking.py
        DESTINATION "${PYTHON_INSTALL_DIR}/${PROJECT_NAME}")

ament_export_dependencies(rosidl_default_runtime)
ament_package()
