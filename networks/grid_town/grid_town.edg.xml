<?xml version="1.0" encoding="UTF-8"?>
<!-- grid_town: edges, id = from-node id + to-node id (e.g. A0B0 / B0A0).
     street: lane 0 = sidewalk (2.0 m), lane 1 = driving lane.
     avenue (row 1: A1..D1, column C: C0..C3): lane 0 = sidewalk, lane 1 = bus lane, lane 2 = driving lane. -->
<edges xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/edges_file.xsd">
    <!-- west-east streets (rows 0..3) -->
    <edge id="A0B0" from="A0" to="B0" type="street" numLanes="2">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" disallow="pedestrian"/>
    </edge>
    <edge id="B0A0" from="B0" to="A0" type="street" numLanes="2">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" disallow="pedestrian"/>
    </edge>
    <edge id="B0C0" from="B0" to="C0" type="street" numLanes="2">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" disallow="pedestrian"/>
    </edge>
    <edge id="C0B0" from="C0" to="B0" type="street" numLanes="2">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" disallow="pedestrian"/>
    </edge>
    <edge id="C0D0" from="C0" to="D0" type="street" numLanes="2">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" disallow="pedestrian"/>
    </edge>
    <edge id="D0C0" from="D0" to="C0" type="street" numLanes="2">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" disallow="pedestrian"/>
    </edge>
    <edge id="A1B1" from="A1" to="B1" type="avenue" numLanes="3">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" allow="bus"/>
        <lane index="2" disallow="pedestrian"/>
    </edge>
    <edge id="B1A1" from="B1" to="A1" type="avenue" numLanes="3">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" allow="bus"/>
        <lane index="2" disallow="pedestrian"/>
    </edge>
    <edge id="B1C1" from="B1" to="C1" type="avenue" numLanes="3">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" allow="bus"/>
        <lane index="2" disallow="pedestrian"/>
    </edge>
    <edge id="C1B1" from="C1" to="B1" type="avenue" numLanes="3">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" allow="bus"/>
        <lane index="2" disallow="pedestrian"/>
    </edge>
    <edge id="C1D1" from="C1" to="D1" type="avenue" numLanes="3">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" allow="bus"/>
        <lane index="2" disallow="pedestrian"/>
    </edge>
    <edge id="D1C1" from="D1" to="C1" type="avenue" numLanes="3">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" allow="bus"/>
        <lane index="2" disallow="pedestrian"/>
    </edge>
    <edge id="A2B2" from="A2" to="B2" type="street" numLanes="2">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" disallow="pedestrian"/>
    </edge>
    <edge id="B2A2" from="B2" to="A2" type="street" numLanes="2">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" disallow="pedestrian"/>
    </edge>
    <edge id="B2C2" from="B2" to="C2" type="street" numLanes="2">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" disallow="pedestrian"/>
    </edge>
    <edge id="C2B2" from="C2" to="B2" type="street" numLanes="2">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" disallow="pedestrian"/>
    </edge>
    <edge id="C2D2" from="C2" to="D2" type="street" numLanes="2">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" disallow="pedestrian"/>
    </edge>
    <edge id="D2C2" from="D2" to="C2" type="street" numLanes="2">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" disallow="pedestrian"/>
    </edge>
    <edge id="A3B3" from="A3" to="B3" type="street" numLanes="2">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" disallow="pedestrian"/>
    </edge>
    <edge id="B3A3" from="B3" to="A3" type="street" numLanes="2">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" disallow="pedestrian"/>
    </edge>
    <edge id="B3C3" from="B3" to="C3" type="street" numLanes="2">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" disallow="pedestrian"/>
    </edge>
    <edge id="C3B3" from="C3" to="B3" type="street" numLanes="2">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" disallow="pedestrian"/>
    </edge>
    <edge id="C3D3" from="C3" to="D3" type="street" numLanes="2">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" disallow="pedestrian"/>
    </edge>
    <edge id="D3C3" from="D3" to="C3" type="street" numLanes="2">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" disallow="pedestrian"/>
    </edge>
    <!-- south-north streets (columns A..D) -->
    <edge id="A0A1" from="A0" to="A1" type="street" numLanes="2">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" disallow="pedestrian"/>
    </edge>
    <edge id="A1A0" from="A1" to="A0" type="street" numLanes="2">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" disallow="pedestrian"/>
    </edge>
    <edge id="A1A2" from="A1" to="A2" type="street" numLanes="2">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" disallow="pedestrian"/>
    </edge>
    <edge id="A2A1" from="A2" to="A1" type="street" numLanes="2">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" disallow="pedestrian"/>
    </edge>
    <edge id="A2A3" from="A2" to="A3" type="street" numLanes="2">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" disallow="pedestrian"/>
    </edge>
    <edge id="A3A2" from="A3" to="A2" type="street" numLanes="2">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" disallow="pedestrian"/>
    </edge>
    <edge id="B0B1" from="B0" to="B1" type="street" numLanes="2">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" disallow="pedestrian"/>
    </edge>
    <edge id="B1B0" from="B1" to="B0" type="street" numLanes="2">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" disallow="pedestrian"/>
    </edge>
    <edge id="B1B2" from="B1" to="B2" type="street" numLanes="2">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" disallow="pedestrian"/>
    </edge>
    <edge id="B2B1" from="B2" to="B1" type="street" numLanes="2">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" disallow="pedestrian"/>
    </edge>
    <edge id="B2B3" from="B2" to="B3" type="street" numLanes="2">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" disallow="pedestrian"/>
    </edge>
    <edge id="B3B2" from="B3" to="B2" type="street" numLanes="2">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" disallow="pedestrian"/>
    </edge>
    <edge id="C0C1" from="C0" to="C1" type="avenue" numLanes="3">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" allow="bus"/>
        <lane index="2" disallow="pedestrian"/>
    </edge>
    <edge id="C1C0" from="C1" to="C0" type="avenue" numLanes="3">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" allow="bus"/>
        <lane index="2" disallow="pedestrian"/>
    </edge>
    <edge id="C1C2" from="C1" to="C2" type="avenue" numLanes="3">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" allow="bus"/>
        <lane index="2" disallow="pedestrian"/>
    </edge>
    <edge id="C2C1" from="C2" to="C1" type="avenue" numLanes="3">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" allow="bus"/>
        <lane index="2" disallow="pedestrian"/>
    </edge>
    <edge id="C2C3" from="C2" to="C3" type="avenue" numLanes="3">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" allow="bus"/>
        <lane index="2" disallow="pedestrian"/>
    </edge>
    <edge id="C3C2" from="C3" to="C2" type="avenue" numLanes="3">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" allow="bus"/>
        <lane index="2" disallow="pedestrian"/>
    </edge>
    <edge id="D0D1" from="D0" to="D1" type="street" numLanes="2">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" disallow="pedestrian"/>
    </edge>
    <edge id="D1D0" from="D1" to="D0" type="street" numLanes="2">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" disallow="pedestrian"/>
    </edge>
    <edge id="D1D2" from="D1" to="D2" type="street" numLanes="2">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" disallow="pedestrian"/>
    </edge>
    <edge id="D2D1" from="D2" to="D1" type="street" numLanes="2">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" disallow="pedestrian"/>
    </edge>
    <edge id="D2D3" from="D2" to="D3" type="street" numLanes="2">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" disallow="pedestrian"/>
    </edge>
    <edge id="D3D2" from="D3" to="D2" type="street" numLanes="2">
        <lane index="0" allow="pedestrian" width="2.00"/>
        <lane index="1" disallow="pedestrian"/>
    </edge>
</edges>
