<?xml version="1.0" encoding="UTF-8"?>
<!-- The default moodcross crossing: a 4-arm priority junction C.
     The AV drives west -> east along the x axis, the human south -> north along the y axis. -->
<nodes xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/nodes_file.xsd">
    <node id="C" x="0.0" y="0.0" type="priority"/>
    <node id="W" x="-100.0" y="0.0" type="priority"/>
    <node id="E" x="60.0" y="0.0" type="priority"/>
    <node id="S" x="0.0" y="-100.0" type="priority"/>
    <node id="N" x="0.0" y="60.0" type="priority"/>
</nodes>
