// The sun's shadow from one depth map of a plant (the pre-lit bake, the lit reference).
uniform sampler2DShadow sun_map;
uniform mat4 m_sun_map;          // world -> the map's clip space

float sun_map_at(vec3 world) {
    vec4 p = m_sun_map * vec4(world, 1.0);
    vec3 s = p.xyz / p.w * 0.5 + 0.5;
    // 3x3 PCF: soft enough that single leaves do not speckle the texture.
    float sum = 0.0;
    vec2 texel = 1.0 / vec2(textureSize(sun_map, 0));
    for (int i = -1; i <= 1; i++)
        for (int j = -1; j <= 1; j++)
            sum += texture(sun_map, vec3(s.xy + vec2(i, j) * texel, s.z - 0.002));
    return sum / 9.0;
}
