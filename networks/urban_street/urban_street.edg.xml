<?xml version="1.0" encoding="UTF-8"?>
<!-- urban_street: edges. Lane 0 is always the sidewalk (right-hand side in driving direction).
     Eastbound E0 / E1 / E2 (the ego direction), westbound -E2 / -E1 / -E0 (one driving lane).
     changeLeft / changeRight list the vehicle classes allowed to change lanes in that direction;
     "authority" only = a solid line for everybody else. -->
<edges xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/edges_file.xsd">
    <!-- main street, eastbound -->
    <!-- E0 (x 0..130): 2 driving lanes with a solid line between them -->
    <edge id="E0" from="W" to="J1" type="main" numLanes="3">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" disallow="pedestrian" changeLeft="authority"/>
        <lane index="2" disallow="pedestrian" changeRight="authority"/>
    </edge>
    <!-- E1 (x 130..270): bus lane (lane 1, bus stop on it) + 2 driving lanes, dashed line -->
    <edge id="E1" from="J1" to="J2" type="main" numLanes="4">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" allow="bus"/>
        <lane index="2" disallow="pedestrian"/>
        <lane index="3" disallow="pedestrian"/>
    </edge>
    <!-- E2 (x 270..400): 2 driving lanes, dashed line; roadside parking area next to lane 1 -->
    <edge id="E2" from="J2" to="E" type="main" numLanes="3">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" disallow="pedestrian"/>
        <lane index="2" disallow="pedestrian"/>
    </edge>
    <!-- main street, westbound: 1 driving lane + sidewalk -->
    <edge id="-E2" from="E" to="J2" type="main" numLanes="2">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" disallow="pedestrian"/>
    </edge>
    <edge id="-E1" from="J2" to="J1" type="main" numLanes="2">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" disallow="pedestrian"/>
    </edge>
    <edge id="-E0" from="J1" to="W" type="main" numLanes="2">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" disallow="pedestrian"/>
    </edge>

    <!-- stubs in line with the main street -->
    <edge id="Wstub" from="Wx" to="W" type="main" numLanes="3">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" disallow="pedestrian"/>
        <lane index="2" disallow="pedestrian"/>
    </edge>
    <edge id="-Wstub" from="W" to="Wx" type="main" numLanes="2">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" disallow="pedestrian"/>
    </edge>
    <edge id="Estub" from="E" to="Ex" type="main" numLanes="3">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" disallow="pedestrian"/>
        <lane index="2" disallow="pedestrian"/>
    </edge>
    <edge id="-Estub" from="Ex" to="E" type="main" numLanes="2">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" disallow="pedestrian"/>
    </edge>

    <!-- side streets (60 m, 1 lane per direction + sidewalks); positive ids run northbound -->
    <edge id="WS" from="WSx" to="W" type="side" numLanes="2">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" disallow="pedestrian"/>
    </edge>
    <edge id="-WS" from="W" to="WSx" type="side" numLanes="2">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" disallow="pedestrian"/>
    </edge>
    <edge id="WN" from="W" to="WNx" type="side" numLanes="2">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" disallow="pedestrian"/>
    </edge>
    <edge id="-WN" from="WNx" to="W" type="side" numLanes="2">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" disallow="pedestrian"/>
    </edge>
    <edge id="ES" from="ESx" to="E" type="side" numLanes="2">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" disallow="pedestrian"/>
    </edge>
    <edge id="-ES" from="E" to="ESx" type="side" numLanes="2">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" disallow="pedestrian"/>
    </edge>
    <edge id="EN" from="E" to="ENx" type="side" numLanes="2">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" disallow="pedestrian"/>
    </edge>
    <edge id="-EN" from="ENx" to="E" type="side" numLanes="2">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" disallow="pedestrian"/>
    </edge>
</edges>
