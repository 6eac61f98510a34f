<?xpacket begin="" id="W5M0MpCehiHzreSzNTczkc9d"?>
<x:xmpmeta xmlns:x="adobe:ns:meta/">
 <rdf:RDF xmlns:rdf="http://www.w3.org/1999/02/22-rdf-syntax-ns#">
  <rdf:Description rdf:about="" xmlns:drone-dji="http://www.dji.com/drone-dji/1.0/"
   drone-dji:AbsoluteAltitude="+152.34"
   drone-dji:RelativeAltitude="+40.10"
   drone-dji:GimbalRollDegree="+0.00"
   drone-dji:GimbalYawDegree="-132.30"
   drone-dji:GimbalPitchDegree="-89.90"
   drone-dji:FlightRollDegree="+1.20"
   drone-dji:FlightYawDegree="-131.80"
   drone-dji:FlightPitchDegree="-3.40"
   drone-dji:DewarpFlag="0"
   drone-dji:DewarpData="2022-06-08;3678.87,3671.85,9.16,-21.40,-0.1134,0.0142,0.0002,-0.0003,-0.0012">
   <drone-dji:CalibratedFocalLength>3666.67</drone-dji:CalibratedFocalLength>
   <drone-dji:GimbalYawDegree>-132.3</drone-dji:GimbalYawDegree>
  </rdf:Description>
 </rdf:RDF>
</x:xmpmeta>
<?xpacket end="w"?>