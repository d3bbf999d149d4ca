<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS defaults for the nodes started by rpr-run (FASTRTPS_DEFAULT_PROFILES_FILE,
  unless the environment already names a file).  Only the writers' heartbeat period
  changes, from Fast DDS' 3 s to 0.1 s: a node that waits at exit until its reliable
  messages are acknowledged then waits about 0.1 s instead of up to 3 s (rpr-run of
  scenario 5: 5.0 s -> 3.5 s of wall time).  The ROS QoS of every topic is unchanged.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="rpr_default_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>100000000</nanosec>
      </heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
