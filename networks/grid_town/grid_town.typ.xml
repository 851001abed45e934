<?xml version="1.0" encoding="UTF-8"?>
<!-- grid_town: edge types. Lane permissions and widths are given per lane in the edge file. -->
<types xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/types_file.xsd">
    <type id="avenue" priority="3" speed="13.89"/>
    <type id="street" priority="2" speed="13.89"/>
</types>
