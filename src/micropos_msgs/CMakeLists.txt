cmake_minimum_required(VERSION 3.16)
project(micropos_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(action_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/AxisCommand.msg"
  "msg/AxisFeedback.msg"
  "msg/AxisReference.msg"
  "msg/ControllerState.msg"
  "msg/PickupSample.msg"
  "msg/PickupSampleBatch.msg"
  "msg/PickupEstimate.msg"
  "msg/PickupEstimateBatch.msg"
  "msg/CentringStatus.msg"
  "msg/PlantTruth.msg"
  "msg/PlantTruthBatch.msg"
  "msg/Progress.msg"
  "srv/StartRun.srv"
  "srv/SetPartPose.srv"
  "action/Centre.action"
  DEPENDENCIES std_msgs action_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
