<?xml version="1.0" encoding="utf-8"?>
<!DOCTYPE nta PUBLIC '-//Uppaal Team//DTD Flat System 1.1//EN' 'http://www.it.uu.se/research/group/darts/uppaal/flat-1_2.dtd'>
<nta>
  <declaration>// CCR timing model: one template per robot; clock bounds in units of 10 ms,
// rounded outwards.  T is the show time (never reset).
clock T;
int[0,2] arr_0 = 0;  // robots arrived at barrier 0
broadcast chan go_0;</declaration>
  <template>
    <name>A</name>
    <declaration>// robot A
clock x;</declaration>
    <location id="A_0"><name>L0</name><label kind="invariant">x &lt;= 1776</label></location>
    <location id="A_1"><name>W0</name></location>
    <location id="A_2"><name>L2</name><label kind="invariant">x &lt;= 2616</label></location>
    <location id="A_3"><name>Done</name></location>
    <location id="A_E0"><name>E0</name><committed/></location>
    <location id="A_C0"><name>C0</name><committed/></location>
    <init ref="A_0"/>
    <transition><source ref="A_E0"/><target ref="A_C0"/><label kind="assignment">arr_0++</label></transition>
    <transition><source ref="A_C0"/><target ref="A_1"/><label kind="guard">arr_0 &lt; 2</label></transition>
    <transition><source ref="A_C0"/><target ref="A_2"/><label kind="guard">arr_0 == 2</label><label kind="synchronisation">go_0!</label><label kind="assignment">arr_0 = 0, x = 0</label></transition>
    <transition><source ref="A_1"/><target ref="A_2"/><label kind="synchronisation">go_0?</label><label kind="assignment">x = 0</label></transition>
    <transition><source ref="A_0"/><target ref="A_E0"/><label kind="guard">x &gt;= 1606</label><label kind="assignment">x = 0</label></transition>
    <transition><source ref="A_2"/><target ref="A_3"/><label kind="guard">x &gt;= 2366</label><label kind="assignment">x = 0</label></transition>
  </template>
  <template>
    <name>B</name>
    <declaration>// robot B
clock x;</declaration>
    <location id="B_0"><name>L0</name><label kind="invariant">x &lt;= 1776</label></location>
    <location id="B_1"><name>W0</name></location>
    <location id="B_2"><name>L2</name><label kind="invariant">x &lt;= 3036</label></location>
    <location id="B_3"><name>Done</name></location>
    <location id="B_E0"><name>E0</name><committed/></location>
    <location id="B_C0"><name>C0</name><committed/></location>
    <init ref="B_0"/>
    <transition><source ref="B_E0"/><target ref="B_C0"/><label kind="assignment">arr_0++</label></transition>
    <transition><source ref="B_C0"/><target ref="B_1"/><label kind="guard">arr_0 &lt; 2</label></transition>
    <transition><source ref="B_C0"/><target ref="B_2"/><label kind="guard">arr_0 == 2</label><label kind="synchronisation">go_0!</label><label kind="assignment">arr_0 = 0, x = 0</label></transition>
    <transition><source ref="B_1"/><target ref="B_2"/><label kind="synchronisation">go_0?</label><label kind="assignment">x = 0</label></transition>
    <transition><source ref="B_0"/><target ref="B_E0"/><label kind="guard">x &gt;= 1606</label><label kind="assignment">x = 0</label></transition>
    <transition><source ref="B_2"/><target ref="B_3"/><label kind="guard">x &gt;= 2746</label><label kind="assignment">x = 0</label></transition>
  </template>
  <system>system A, B;</system>
  <queries>
    <query><formula>A[] (deadlock imply (A.Done &amp;&amp; B.Done))</formula><comment>no deadlock except a finished show</comment></query>
    <query><formula>sup{not (A.Done &amp;&amp; B.Done)}: T</formula><comment>latest finish, in units of 0.01 s</comment></query>
  </queries>
</nta>
