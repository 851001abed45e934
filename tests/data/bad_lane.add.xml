<?xml version="1.0" encoding="UTF-8"?>
<additional>
    <busStop id="bsX" lane="NOPE_0" startPos="10" endPos="30"/>
</additional>
