<QTM_Parameters_Ver_1.25>
    <The_3D>
        <AxisUpwards>+Z</AxisUpwards>
        <CalibrationTime>2019-09-17 16:00:43</CalibrationTime>
        <Labels>3</Labels>
        <Label>
            <Name>VF_LeftShoulder</Name>
            <RGBColor>2124031</RGBColor>
            <Trajectory_Type>Measured</Trajectory_Type>
        </Label>
        <Label>
            <Name>VF_Spine</Name>
            <RGBColor>2124031</RGBColor>
            <Trajectory_Type>Measured</Trajectory_Type>
        </Label>
        <Label>
            <Name>Table - 4</Name>
            <RGBColor>16711680</RGBColor>
            <Trajectory_Type>-</Trajectory_Type>
        </Label>
        <Bones>
            <Bone From="VF_LeftShoulder" To="VF_Spine" Color="1732959616"/>
        </Bones>
    </The_3D>
</QTM_Parameters_Ver_1.25>
