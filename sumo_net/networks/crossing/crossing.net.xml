<?xml version="1.0" encoding="UTF-8"?>

<!-- generated on 2026-12-14T04:19:00.940445+00:00 by Eclipse SUMO netconvert 1.28.0
<netconvertConfiguration xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/netconvertConfiguration.xsd">

    <input>
        <node-files value="crossing.nod.xml"/>
        <edge-files value="crossing.edg.xml"/>
    </input>

    <output>
        <output-file value="crossing.net.xml"/>
    </output>

    <junctions>
        <no-turnarounds value="true"/>
    </junctions>

    <report>
        <no-warnings value="true"/>
    </report>

</netconvertConfiguration>
-->

<net version="1.20" junctionCornerDetail="5" limitTurnSpeed="5.50" xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/net_file.xsd">

    <location netOffset="100.00,100.00" convBoundary="0.00,0.00,160.00,160.00" origBoundary="-100.00,-100.00,60.00,60.00" projParameter="!"/>

    <edge id=":C_0" function="internal">
        <lane id=":C_0_0" index="0" speed="6.51" length="9.03" shape="101.60,92.80 101.95,95.25 103.00,97.00 104.75,98.05 107.20,98.40"/>
    </edge>
    <edge id=":C_1" function="internal">
        <lane id=":C_1_0" index="0" speed="16.67" length="11.20" shape="101.60,92.80 101.60,104.00"/>
    </edge>
    <edge id=":C_2" function="internal">
        <lane id=":C_2_0" index="0" speed="16.67" length="11.20" shape="96.00,98.40 107.20,98.40"/>
    </edge>
    <edge id=":C_3" function="internal">
        <lane id=":C_3_0" index="0" speed="6.51" length="9.03" shape="96.00,98.40 98.45,98.75 100.20,99.80 101.25,101.55 101.60,104.00"/>
    </edge>

    <edge id="C2E" from="C" to="E" priority="2">
        <lane id="C2E_0" index="0" speed="16.67" length="52.80" shape="107.20,98.40 160.00,98.40"/>
    </edge>
    <edge id="C2N" from="C" to="N" priority="1">
        <lane id="C2N_0" index="0" speed="16.67" length="56.00" shape="101.60,104.00 101.60,160.00"/>
    </edge>
    <edge id="S2C" from="S" to="C" priority="1">
        <lane id="S2C_0" index="0" speed="16.67" length="92.80" shape="101.60,0.00 101.60,92.80"/>
    </edge>
    <edge id="W2C" from="W" to="C" priority="2">
        <lane id="W2C_0" index="0" speed="16.67" length="96.00" shape="0.00,98.40 96.00,98.40"/>
    </edge>

    <junction id="C" type="priority" x="100.00" y="100.00" incLanes="S2C_0 W2C_0" intLanes=":C_0_0 :C_1_0 :C_2_0 :C_3_0" shape="100.00,104.00 103.20,104.00 103.64,101.78 104.20,101.00 104.98,100.44 105.98,100.11 107.20,100.00 107.20,96.80 104.98,96.36 104.20,95.80 103.64,95.02 103.31,94.02 103.20,92.80 100.00,92.80 99.56,95.02 99.00,95.80 98.22,96.36 97.22,96.69 96.00,96.80 96.00,100.00 98.22,100.44 99.00,101.00 99.56,101.78 99.89,102.78">
        <request index="0" response="0100" foes="0100" cont="0"/>
        <request index="1" response="1100" foes="1100" cont="0"/>
        <request index="2" response="0000" foes="0011" cont="0"/>
        <request index="3" response="0000" foes="0010" cont="0"/>
    </junction>
    <junction id="E" type="dead_end" x="160.00" y="100.00" incLanes="C2E_0" intLanes="" shape="160.00,96.80 160.00,100.00"/>
    <junction id="N" type="dead_end" x="100.00" y="160.00" incLanes="C2N_0" intLanes="" shape="103.20,160.00 100.00,160.00"/>
    <junction id="S" type="dead_end" x="100.00" y="0.00" incLanes="" intLanes="" shape="100.00,0.00 103.20,0.00"/>
    <junction id="W" type="dead_end" x="0.00" y="100.00" incLanes="" intLanes="" shape="0.00,100.00 0.00,96.80"/>

    <connection from="S2C" to="C2E" fromLane="0" toLane="0" via=":C_0_0" dir="r" state="m"/>
    <connection from="S2C" to="C2N" fromLane="0" toLane="0" via=":C_1_0" dir="s" state="m"/>
    <connection from="W2C" to="C2E" fromLane="0" toLane="0" via=":C_2_0" dir="s" state="M"/>
    <connection from="W2C" to="C2N" fromLane="0" toLane="0" via=":C_3_0" dir="l" state="M"/>

    <connection from=":C_0" to="C2E" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":C_1" to="C2N" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":C_2" to="C2E" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":C_3" to="C2N" fromLane="0" toLane="0" dir="l" state="M"/>

</net>
