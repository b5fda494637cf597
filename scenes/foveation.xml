<?xml version="1.0" encoding="utf-8"?>
<!-- The paper's foveation training scene: a white sphere in the visual field of two eyes at
     the origin looking along +z (metres; +x is the eyes' left, +y up). Lit like the paper's
     Phong renderer: a point light whose shadow rays make the terminator, plus an ambient
     term (a constant environment that lights surfaces but is hidden from the eyes, so the
     background stays black as in Fig. 6). Move the sphere with $target_x/y/z and $radius or,
     between batches, with biolab.SceneObjects(scene).move("target", ...). -->
<scene version="3.0.0">
    <default name="target_x" value="-0.2"/>
    <default name="target_y" value="-0.15"/>
    <default name="target_z" value="1.0"/>
    <default name="radius" value="0.06"/>
    <default name="light" value="8.0"/>
    <default name="ambient" value="0.05"/>

    <integrator type="direct">
        <boolean name="hide_emitters" value="true"/>
    </integrator>

    <shape type="sphere" id="target">
        <point name="center" x="$target_x" y="$target_y" z="$target_z"/>
        <float name="radius" value="$radius"/>
        <bsdf type="diffuse">
            <rgb name="reflectance" value="0.8, 0.8, 0.8"/>
        </bsdf>
    </shape>

    <emitter type="point" id="light">
        <point name="position" x="0.5" y="1.0" z="-0.5"/>
        <rgb name="intensity" value="$light"/>
    </emitter>

    <emitter type="constant" id="ambient">
        <rgb name="radiance" value="$ambient"/>
    </emitter>
</scene>
