<?xml version="1.0" encoding="UTF-8"?>
<!-- grid_town: connection fixes. At C1 the two bus avenues cross; netconvert would let buses turn
     left out of the (rightmost) bus lanes, across the driving lane and into each other's path.
     Buses turn left from the driving lane (lane 2) there instead. -->
<connections xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/connections_file.xsd">
    <delete from="C0C1" to="C1B1" fromLane="1" toLane="1"/>
    <delete from="C2C1" to="C1D1" fromLane="1" toLane="1"/>
    <delete from="B1C1" to="C1C2" fromLane="1" toLane="1"/>
    <delete from="D1C1" to="C1C0" fromLane="1" toLane="1"/>
</connections>
