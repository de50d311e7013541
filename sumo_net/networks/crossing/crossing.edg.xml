<?xml version="1.0" encoding="UTF-8"?>
<!-- One-way, one-lane arms. The AV's road has the higher priority so that SUMO's own
     right-of-way model (the `sumo` driver) yields the human car to the AV. -->
<edges xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/edges_file.xsd">
    <edge id="W2C" from="W" to="C" priority="2" numLanes="1" speed="16.67"/>
    <edge id="C2E" from="C" to="E" priority="2" numLanes="1" speed="16.67"/>
    <edge id="S2C" from="S" to="C" priority="1" numLanes="1" speed="16.67"/>
    <edge id="C2N" from="C" to="N" priority="1" numLanes="1" speed="16.67"/>
</edges>
