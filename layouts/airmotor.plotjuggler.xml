<?xml version='1.0' encoding='UTF-8'?>
<!-- airmotor_sim: speed and setpoint, chamber pressures, valve commands.
     PlotJuggler: Layout > Load layout; live with the "ROS2 Topic Subscriber" streamer,
     or over a bag recorded with `record` (File > Load data, MCAP). -->
<root>
 <tabbed_widget name="Main Window" parent="main_window">
  <Tab containers="1" tab_name="air motor">
   <Container>
    <DockSplitter count="3" orientation="-" sizes="0.333333;0.333333;0.333333">
     <DockArea name="speed and setpoint [rad/s]">
      <plot flip_x="false" flip_y="false" mode="TimeSeries" style="Lines">
       <range bottom="-60" left="0" right="10" top="60"/>
       <limitY/>
       <curve color="#1f77b4" name="/joint_states/rotor_joint/velocity"/>
       <curve color="#d62728" name="/speed_setpoint/data"/>
      </plot>
     </DockArea>
     <DockArea name="chamber pressures (absolute) [Pa]">
      <plot flip_x="false" flip_y="false" mode="TimeSeries" style="Lines">
       <range bottom="100000" left="0" right="10" top="700000"/>
       <limitY/>
       <curve color="#1f77b4" name="/chamber_a/pressure/fluid_pressure"/>
       <curve color="#ff7f0e" name="/chamber_b/pressure/fluid_pressure"/>
      </plot>
     </DockArea>
     <DockArea name="valve commands (spool displacement) [m]">
      <plot flip_x="false" flip_y="false" mode="TimeSeries" style="Lines">
       <range bottom="-0.005" left="0" right="10" top="0.005"/>
       <limitY/>
       <curve color="#1f77b4" name="/valve_a/command/data"/>
       <curve color="#ff7f0e" name="/valve_b/command/data"/>
      </plot>
     </DockArea>
    </DockSplitter>
   </Container>
  </Tab>
  <currentTabIndex index="0"/>
 </tabbed_widget>
 <use_relative_time_offset enabled="1"/>
 <Plugins>
  <plugin ID="DataLoad MCAP"/>
  <plugin ID="ROS2 Topic Subscriber">
   <use_header_stamp value="false"/>
   <discard_large_arrays value="true"/>
   <max_array_size value="100"/>
   <boolean_strings_to_number value="true"/>
   <remove_suffix_from_strings value="true"/>
   <selected_topics value="/joint_states;/speed_setpoint;/chamber_a/pressure;/chamber_b/pressure;/valve_a/command;/valve_b/command"/>
  </plugin>
 </Plugins>
 <previouslyLoaded_Datafiles/>
 <previouslyLoaded_Streamer name="ROS2 Topic Subscriber"/>
 <customMathEquations/>
 <snippets/>
</root>
