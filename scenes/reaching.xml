<?xml version="1.0" encoding="utf-8"?>
<!-- The paper's limb-vision training scene: a red sphere (the reaching target) in front of
     the eyes, over a dark floor that shows the point light's shadow; ambient light hidden
     from the eyes as in foveation.xml. The body joins this scene through the MuJoCo bridge. -->
<scene version="3.0.0">
    <default name="target_x" value="0.1"/>
    <default name="target_y" value="-0.2"/>
    <default name="target_z" value="0.55"/>
    <default name="radius" value="0.05"/>
    <default name="light" value="8.0"/>
    <default name="ambient" value="0.05"/>

    <integrator type="direct">
        <boolean name="hide_emitters" value="true"/>
    </integrator>

    <shape type="sphere" id="target">
        <point name="center" x="$target_x" y="$target_y" z="$target_z"/>
        <float name="radius" value="$radius"/>
        <bsdf type="diffuse">
            <rgb name="reflectance" value="0.8, 0.05, 0.05"/>
        </bsdf>
    </shape>

    <shape type="rectangle" id="floor">
        <transform name="to_world">
            <rotate x="1" angle="-90"/>
            <scale value="2"/>
            <translate y="-0.6" z="1.0"/>
        </transform>
        <bsdf type="diffuse">
            <rgb name="reflectance" value="0.15, 0.15, 0.15"/>
        </bsdf>
    </shape>

    <emitter type="point" id="light">
        <point name="position" x="0.3" y="1.0" z="0.2"/>
        <rgb name="intensity" value="$light"/>
    </emitter>

    <emitter type="constant" id="ambient">
        <rgb name="radiance" value="$ambient"/>
    </emitter>
</scene>
