<?xml version="1.0" encoding="UTF-8"?>
<!-- urban_street: edge types. Lane permissions and widths are given per lane in the edge file. -->
<types xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/types_file.xsd">
    <type id="main" priority="3" speed="13.89"/>
    <type id="side" priority="1" speed="8.33"/>
</types>
