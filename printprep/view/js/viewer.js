// printprep's 3D viewer: three.js with its OrbitControls, bundled by build.sh into ../static/viewer.min.js.
// One function, used by the `printprep view` page and by the QA report (which inlines the bundle):
//   const v = printprepViewer.create(container);
//   v.setMesh(bytes);            // the binary mesh printprep writes (printprep/view/payload.py)
//   v.setPoints(bytes);          // the cloud, to overlay; v.showPoints(true|false)
//   v.setLayer(name);            // "plain" or one of the mesh's face layers (overhang, thickness, ...)
import {
  AmbientLight, BufferAttribute, BufferGeometry, Box3, Color, DirectionalLight, DoubleSide, Mesh,
  MeshStandardMaterial, PerspectiveCamera, Points, PointsMaterial, Scene, Vector3, WebGLRenderer,
} from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';

const BASE = [0.72, 0.75, 0.80];

// The payload: "PPM1", uint32 vertices, uint32 faces, uint32 layers, float32 xyz..., uint16|uint32 faces...,
// then per layer: uint8 name length, name (ASCII), uint8 per face (0..255); then the JSON legend of the layers.
function parseMesh(buffer) {
  const view = new DataView(buffer);
  const magic = String.fromCharCode(view.getUint8(0), view.getUint8(1), view.getUint8(2), view.getUint8(3));
  if (magic !== 'PPM1') throw new Error('not a printprep mesh payload');
  const nv = view.getUint32(4, true), nf = view.getUint32(8, true), nl = view.getUint32(12, true);
  let at = 16;
  const positions = new Float32Array(buffer.slice(at, at + nv * 12)); at += nv * 12;
  const wide = nv > 65535;
  const faces = wide ? new Uint32Array(buffer.slice(at, at + nf * 12)) : new Uint16Array(buffer.slice(at, at + nf * 6));
  at += nf * (wide ? 12 : 6);
  at += (4 - (at % 4)) % 4;
  const layers = {};
  for (let i = 0; i < nl; i++) {
    const n = view.getUint8(at); at += 1;
    let name = '';
    for (let k = 0; k < n; k++) name += String.fromCharCode(view.getUint8(at + k));
    at += n;
    layers[name] = new Uint8Array(buffer.slice(at, at + nf)); at += nf;
  }
  return { positions, faces, layers, nv, nf };
}

// colours of a layer's values 0..255: "flag" grey/red, "ramp" red -> yellow -> green
const RAMPS = {
  flag: (t) => (t > 127 ? [0.86, 0.20, 0.18] : BASE),
  ramp: (t) => {
    const x = t / 255;
    return x < 0.5 ? [0.84, 0.19 + 1.4 * x, 0.15] : [0.84 - 1.3 * (x - 0.5), 0.89, 0.15 + 0.3 * (x - 0.5)];
  },
};

export function create(container, options = {}) {
  const renderer = new WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
  renderer.setPixelRatio(window.devicePixelRatio || 1);
  renderer.setClearColor(new Color(options.background || '#f6f7f9'));
  container.appendChild(renderer.domElement);
  const scene = new Scene();
  const camera = new PerspectiveCamera(35, 1, 0.01, 1e7);
  scene.add(new AmbientLight(0xffffff, 0.55));
  const sun = new DirectionalLight(0xffffff, 1.6);
  camera.add(sun);
  sun.position.set(1, 1, 2);
  scene.add(camera);
  const controls = new OrbitControls(camera, renderer.domElement);
  controls.enableDamping = false;
  let mesh = null, points = null, data = null, fitted = false, pointsShown = false, layer = 'plain';
  const legends = options.legends || { overhang: 'flag', thickness: 'ramp' };

  function resize() {
    const w = container.clientWidth || 640, h = container.clientHeight || 480;
    renderer.setSize(w, h, false);
    renderer.domElement.style.width = '100%';
    renderer.domElement.style.height = '100%';
    camera.aspect = w / h;
    camera.updateProjectionMatrix();
    draw();
  }
  function draw() { renderer.render(scene, camera); }
  controls.addEventListener('change', draw);
  new ResizeObserver(resize).observe(container);

  function colours() {
    const values = layer !== 'plain' ? data.layers[layer] : null;
    const ramp = values ? RAMPS[legends[layer] || 'ramp'] : null;
    const out = new Float32Array(data.nf * 9);
    for (let f = 0; f < data.nf; f++) {
      const c = values ? ramp(values[f]) : BASE;
      for (let k = 0; k < 3; k++) out.set(c, f * 9 + k * 3);
    }
    return out;
  }

  function fit(box) {
    const size = box.getSize(new Vector3()).length() || 1;
    const centre = box.getCenter(new Vector3());
    controls.target.copy(centre);
    camera.near = size / 1000; camera.far = size * 100;
    camera.position.copy(centre).add(new Vector3(0.9, -1.3, 0.8).normalize().multiplyScalar(size * 1.6));
    camera.up.set(0, 0, 1);
    camera.updateProjectionMatrix();
    controls.update();
  }

  return {
    canvas: renderer.domElement,
    setMesh(buffer) {
      data = parseMesh(buffer);
      const corners = new Float32Array(data.nf * 9);
      for (let f = 0; f < data.nf; f++) {
        for (let k = 0; k < 3; k++) {
          const v = data.faces[f * 3 + k];
          corners[f * 9 + k * 3] = data.positions[v * 3];
          corners[f * 9 + k * 3 + 1] = data.positions[v * 3 + 1];
          corners[f * 9 + k * 3 + 2] = data.positions[v * 3 + 2];
        }
      }
      const geometry = new BufferGeometry();
      geometry.setAttribute('position', new BufferAttribute(corners, 3));
      if (!(layer in data.layers)) layer = 'plain';
      geometry.setAttribute('color', new BufferAttribute(colours(), 3));
      geometry.computeVertexNormals();
      if (mesh) { scene.remove(mesh); mesh.geometry.dispose(); }
      mesh = new Mesh(geometry, new MeshStandardMaterial({ vertexColors: true, flatShading: true, side: DoubleSide, roughness: 0.8, metalness: 0.0 }));
      scene.add(mesh);
      if (!fitted && data.nf > 0) { geometry.computeBoundingBox(); fit(geometry.boundingBox); fitted = true; }
      draw();
      return { faces: data.nf, vertices: data.nv, layers: Object.keys(data.layers) };
    },
    setPoints(buffer) {
      const xyz = new Float32Array(buffer);
      const geometry = new BufferGeometry();
      geometry.setAttribute('position', new BufferAttribute(xyz, 3));
      geometry.computeBoundingBox();
      const size = geometry.boundingBox.getSize(new Vector3()).length() || 1;
      if (points) { scene.remove(points); points.geometry.dispose(); }
      points = new Points(geometry, new PointsMaterial({ color: 0x1d4ed8, size: size / 400 }));
      points.visible = pointsShown;
      scene.add(points);
      if (!fitted) { fit(geometry.boundingBox); fitted = true; }
      draw();
    },
    showPoints(on) { pointsShown = !!on; if (points) points.visible = pointsShown; draw(); },
    setLayer(name) {
      layer = name;
      if (mesh) { mesh.geometry.setAttribute('color', new BufferAttribute(colours(), 3)); }
      draw();
    },
    layers() { return data ? Object.keys(data.layers) : []; },
    draw,
  };
}
