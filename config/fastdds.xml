<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS defaults for the nodes started by rpr-run and by the tests
  (FASTRTPS_DEFAULT_PROFILES_FILE, unless the environment already names a file).
  The ROS QoS of every topic is unchanged; two timings change:

  - the writers' heartbeat period, from Fast DDS' 3 s to 0.1 s: a node that waits at exit
    until its reliable messages are acknowledged then waits about 0.1 s instead of up to
    3 s;
  - the participants' announcement period, from 3 s to 0.5 s: a node that starts after the
    others (rpr-run starts the plant once the recorder records the controller) is matched
    on the next announcement instead of up to 3 s later.  The lease stays Fast DDS' 20 s.

  What each saves is in docs/performance.md ("Fast DDS timings").
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="rpr_default_participant" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <leaseAnnouncement>
            <sec>0</sec>
            <nanosec>500000000</nanosec>
          </leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
  <data_writer profile_name="rpr_default_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>100000000</nanosec>
      </heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
