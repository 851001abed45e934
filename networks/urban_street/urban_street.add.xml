<?xml version="1.0" encoding="UTF-8"?>
<!-- urban_street: stops. Lane lengths in the built net: E1_1 = 132.00 m, E2_1 = 118.80 m. -->
<additional xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/additional_file.xsd">
    <!-- bus stop on the bus lane of E1 (room for two 12 m buses) -->
    <busStop id="bs_E1" lane="E1_1" startPos="60.00" endPos="90.00" friendlyPos="false" name="Main Street"/>
    <!-- on-street parking beside the right driving lane of E2: 60 m, parallel spaces of 6 m -->
    <parkingArea id="pa_E2" lane="E2_1" startPos="30.00" endPos="90.00" roadsideCapacity="10" onRoad="false" width="2.50" angle="0" friendlyPos="false" name="Main Street parking"/>
</additional>
