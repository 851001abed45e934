<?xml version="1.0" encoding="UTF-8"?>
<!-- two_way_single: stops. Lane lengths in the built net: E0_1 = -E0_1 = 285.60 m. -->
<additional xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/additional_file.xsd">
    <!-- bus stop on the (only) eastbound driving lane: a stopped bus blocks the lane -->
    <busStop id="bs_E0" lane="E0_1" startPos="130.00" endPos="150.00" friendlyPos="false" name="Halfway"/>
    <!-- roadside parking beside the westbound driving lane: 30 m, parallel spaces of 6 m -->
    <parkingArea id="pa_-E0" lane="-E0_1" startPos="100.00" endPos="130.00" roadsideCapacity="5" onRoad="false" width="2.50" angle="0" friendlyPos="false" name="Halfway parking"/>
</additional>
