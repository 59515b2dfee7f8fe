<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>edf_ros</name>
  <version>0.1.0</version>
  <description>Equivariant Descriptor Fields (Ryu et al., ICLR 2023) for few-shot pick-and-place: SE(3)-equivariant energy model, SE(3) sampling and training, PyBullet world, and ROS 2 nodes.</description>
  <maintainer email="edf-ros@example.org">edf_ros developers</maintainer>
  <license>MIT</license>

  <depend>rclpy</depend>
  <depend>sensor_msgs</depend>
  <depend>geometry_msgs</depend>
  <depend>std_msgs</depend>
  <depend>std_srvs</depend>
  <depend>visualization_msgs</depend>
  <depend>edf_interfaces</depend>

  <!-- Python libraries, by rosdep key where one exists. torch==2.13.0, e3nn,
       pybullet and manifold3d are installed from requirements.txt (pinned). -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-trimesh-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
