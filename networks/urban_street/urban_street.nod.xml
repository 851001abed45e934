<?xml version="1.0" encoding="UTF-8"?>
<!-- urban_street: nodes. Coordinates in metres; the main street runs along y = 0 from x = 0 to x = 400. -->
<nodes xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/nodes_file.xsd">
    <!-- junctions at the ends of the main street (crossings with 60 m side streets) -->
    <node id="W" x="0.0" y="0.0" type="priority"/>
    <node id="E" x="400.0" y="0.0" type="priority"/>
    <!-- splits along the main street where the lane layout changes -->
    <node id="J1" x="130.0" y="0.0" type="priority"/>
    <node id="J2" x="270.0" y="0.0" type="priority"/>
    <!-- ends of the stubs -->
    <node id="Wx" x="-60.0" y="0.0" type="dead_end"/>
    <node id="WNx" x="0.0" y="60.0" type="dead_end"/>
    <node id="WSx" x="0.0" y="-60.0" type="dead_end"/>
    <node id="Ex" x="460.0" y="0.0" type="dead_end"/>
    <node id="ENx" x="400.0" y="60.0" type="dead_end"/>
    <node id="ESx" x="400.0" y="-60.0" type="dead_end"/>
</nodes>
