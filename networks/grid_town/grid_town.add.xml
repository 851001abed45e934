<?xml version="1.0" encoding="UTF-8"?>
<!-- grid_town: stops. Bus stops sit on the bus lanes (lane 1) of the avenues (row 1, column C);
     parking areas beside the driving lane (lane 1) of one-lane streets. Lane lengths in the built
     net: A1B1 / B1A1 135.60 m, C0C1 132.40 m, C2C3 / C3C2 135.60 m, A2B2 135.60 m,
     B3C3 132.40 m, D0D1 134.40 m. -->
<additional xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/additional_file.xsd">
    <busStop id="bs_A1B1" lane="A1B1_1" startPos="60.00" endPos="90.00" friendlyPos="false" name="West Avenue eastbound"/>
    <busStop id="bs_B1A1" lane="B1A1_1" startPos="45.00" endPos="75.00" friendlyPos="false" name="West Avenue westbound"/>
    <busStop id="bs_C0C1" lane="C0C1_1" startPos="50.00" endPos="80.00" friendlyPos="false" name="South Avenue northbound"/>
    <busStop id="bs_C2C3" lane="C2C3_1" startPos="50.00" endPos="80.00" friendlyPos="false" name="North Avenue northbound"/>
    <busStop id="bs_C3C2" lane="C3C2_1" startPos="55.00" endPos="85.00" friendlyPos="false" name="North Avenue southbound"/>

    <parkingArea id="pa_A2B2" lane="A2B2_1" startPos="40.00" endPos="100.00" roadsideCapacity="10" onRoad="false" width="2.50" angle="0" friendlyPos="false" name="A2-B2 parking"/>
    <parkingArea id="pa_B3C3" lane="B3C3_1" startPos="40.00" endPos="100.00" roadsideCapacity="10" onRoad="false" width="2.50" angle="0" friendlyPos="false" name="B3-C3 parking"/>
    <parkingArea id="pa_D0D1" lane="D0D1_1" startPos="40.00" endPos="100.00" roadsideCapacity="10" onRoad="false" width="2.50" angle="0" friendlyPos="false" name="D0-D1 parking"/>
</additional>
