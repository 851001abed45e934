<?xml version="1.0" encoding="UTF-8"?>
<!-- urban_street: explicit lane connections along the main street (eastbound).
     Without them netconvert connects E0_1 only to the bus lane E1_1, which would trap
     passenger cars on E0_1 behind the solid line. -->
<connections xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/connections_file.xsd">
    <!-- J1: 2 driving lanes -> bus lane + 2 driving lanes -->
    <connection from="E0" to="E1" fromLane="1" toLane="1"/>  <!-- buses into the bus lane -->
    <connection from="E0" to="E1" fromLane="1" toLane="2"/>
    <connection from="E0" to="E1" fromLane="2" toLane="3"/>
    <!-- J2: bus lane ends, merging into E2_1 -->
    <connection from="E1" to="E2" fromLane="1" toLane="1"/>
    <connection from="E1" to="E2" fromLane="2" toLane="1"/>
    <connection from="E1" to="E2" fromLane="3" toLane="2"/>
</connections>
