#version 330 core
// One triangle over the whole viewport (no vertex buffer: gl_VertexID 0, 1, 2), for
// resolve.frag.glsl.
void main() {
    gl_Position = vec4(vec2(gl_VertexID & 1, gl_VertexID >> 1) * 4.0 - 1.0, 0.0, 1.0);
}
