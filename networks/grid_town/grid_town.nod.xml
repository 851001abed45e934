<?xml version="1.0" encoding="UTF-8"?>
<!-- grid_town: 4 x 4 junctions, 150 m apart. Id = column letter (x = 0, 150, 300, 450 for A..D)
     + row digit (y = 0, 150, 300, 450 for 0..3). The four inner junctions have traffic lights. -->
<nodes xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/nodes_file.xsd">
    <node id="A0" x="0.0" y="0.0" type="priority"/>
    <node id="B0" x="150.0" y="0.0" type="priority"/>
    <node id="C0" x="300.0" y="0.0" type="priority"/>
    <node id="D0" x="450.0" y="0.0" type="priority"/>
    <node id="A1" x="0.0" y="150.0" type="priority"/>
    <node id="B1" x="150.0" y="150.0" type="traffic_light"/>
    <node id="C1" x="300.0" y="150.0" type="traffic_light"/>
    <node id="D1" x="450.0" y="150.0" type="priority"/>
    <node id="A2" x="0.0" y="300.0" type="priority"/>
    <node id="B2" x="150.0" y="300.0" type="traffic_light"/>
    <node id="C2" x="300.0" y="300.0" type="traffic_light"/>
    <node id="D2" x="450.0" y="300.0" type="priority"/>
    <node id="A3" x="0.0" y="450.0" type="priority"/>
    <node id="B3" x="150.0" y="450.0" type="priority"/>
    <node id="C3" x="300.0" y="450.0" type="priority"/>
    <node id="D3" x="450.0" y="450.0" type="priority"/>
</nodes>
