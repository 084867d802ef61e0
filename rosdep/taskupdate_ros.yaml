# rosdep rules for the keys of package.xml that rosdistro may not define (the Cyclone DDS Python binding is
# only on PyPI).  Use:  echo "yaml file://$PWD/rosdep/taskupdate_ros.yaml" | sudo tee /etc/ros/rosdep/sources.list.d/10-taskupdate.list
#                       rosdep update && rosdep install --from-paths . --ignore-src -y
python3-cyclonedds-pip:
  debian:
    pip:
      packages: [cyclonedds==11.0.1]
  ubuntu:
    pip:
      packages: [cyclonedds==11.0.1]
