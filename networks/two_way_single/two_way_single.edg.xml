<?xml version="1.0" encoding="UTF-8"?>
<!-- two_way_single: edges. Lane 0 = sidewalk (2.0 m, pedestrians only), lane 1 = the driving lane.
     Opposite driving lanes (E0_1 / -E0_1 etc.) become <neigh> pairs via opposites.guess. -->
<edges xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/edges_file.xsd">
    <!-- main street, eastbound (x 0..300) -->
    <edge id="E0" from="W" to="E" type="main" numLanes="2">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" disallow="pedestrian"/>
    </edge>
    <!-- main street, westbound -->
    <edge id="-E0" from="E" to="W" type="main" numLanes="2">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" disallow="pedestrian"/>
    </edge>
    <!-- stubs in line with the main street -->
    <edge id="Wstub" from="Wx" to="W" type="main" numLanes="2">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" disallow="pedestrian"/>
    </edge>
    <edge id="-Wstub" from="W" to="Wx" type="main" numLanes="2">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" disallow="pedestrian"/>
    </edge>
    <edge id="Estub" from="E" to="Ex" type="main" numLanes="2">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" disallow="pedestrian"/>
    </edge>
    <edge id="-Estub" from="Ex" to="E" type="main" numLanes="2">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" disallow="pedestrian"/>
    </edge>
    <!-- side streets (60 m); positive ids run northbound -->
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
