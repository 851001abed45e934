<?xml version="1.0" encoding="UTF-8"?>
<!-- two_way_single: edge types. Every edge has a sidewalk (lane 0, 2.0 m) and one driving lane
     (lane 1, default width 3.2 m); the lanes are spelled out in the edge file. -->
<types xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/types_file.xsd">
    <type id="main" priority="3" speed="13.89"/>
    <type id="side" priority="1" speed="8.33"/>
</types>
