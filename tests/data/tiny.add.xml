<?xml version="1.0" encoding="UTF-8"?>
<!-- Known-answer additional file for tests/data/tiny.net.xml. -->
<additional>
    <busStop id="bs0" lane="E1_0" startPos="10" endPos="30"/>
    <parkingArea id="pa0" lane="E0_1" startPos="20" endPos="40" width="2.5" roadsideCapacity="4"/>
    <poly id="house" type="building" color="grey" fill="1" shape="120,-6.4 180,-6.4 180,-20 120,-20"/>
    <poly id="lot" type="amenity.parking" color="grey" fill="1" shape="20,10 60,10 60,30 20,30"/>
</additional>
