/** The arm in 3-D: the shipped URDF at the measured joint angles, paths, the reference and the
 * human force, with orbit and zoom; the Live view and the run comparison both draw in one. */

import * as THREE from "three";
import { OrbitControls } from "three/addons/controls/OrbitControls.js";
import URDFLoader, { type URDFRobot } from "urdf-loader";
// The file sim/src/lwr4.rs is checked against and the server gives Foxglove: one arm for all.
import URDF from "../../sim/urdf/lwr4plus.urdf?raw";

/** The URDF's revolute joints in the order of the contract's `q` (A1, A2, E1, A3, A4, A5, A6). */
export const JOINTS = [
  "lwr_a1_joint",
  "lwr_a2_joint",
  "lwr_e1_joint",
  "lwr_a3_joint",
  "lwr_a4_joint",
  "lwr_a5_joint",
  "lwr_a6_joint",
] as const;

/** The URDF's links, base to flange (the flange is link 7's origin). */
export const LINKS = [0, 1, 2, 3, 4, 5, 6, 7].map((i) => `lwr_link_${i}`);

/** Metres of arrow per newton of force (as server/src/scene.rs draws it for Foxglove). */
export const ARROW_M_PER_N = 0.01;

type Vec = ArrayLike<number>;

const v3 = (p: Vec) => new THREE.Vector3(p[0], p[1], p[2]);

/** A polyline whose points are replaced as a whole; its buffer grows in powers of two points
 * (three numbers each: a length that is no multiple of 3 reads past the end). */
class Polyline {
  readonly line: THREE.Line;
  private buffer = new Float32Array(0);
  count = 0;

  constructor(color: number | string, opacity = 1) {
    const material = new THREE.LineBasicMaterial({ color, transparent: opacity < 1, opacity });
    this.line = new THREE.Line(new THREE.BufferGeometry(), material);
    this.line.frustumCulled = false;
  }

  set(points: Vec[], stride = 1) {
    const n = Math.ceil(points.length / stride);
    if (n * 3 > this.buffer.length) {
      this.buffer = new Float32Array(3 * Math.max(1024, 2 ** Math.ceil(Math.log2(n))));
      this.line.geometry.setAttribute("position", new THREE.BufferAttribute(this.buffer, 3));
    }
    let j = 0;
    for (let i = 0; i < points.length; i += stride) {
      const p = points[i];
      this.buffer[j++] = p[0];
      this.buffer[j++] = p[1];
      this.buffer[j++] = p[2];
    }
    this.count = n;
    this.line.geometry.setDrawRange(0, n);
    const attr = this.line.geometry.getAttribute("position") as THREE.BufferAttribute | undefined;
    if (attr) attr.needsUpdate = true;
  }

  dispose() {
    this.line.geometry.dispose();
    (this.line.material as THREE.Material).dispose();
  }
}

/** A 3-D view in a canvas. Robot base frame = world frame, z up, metres. */
export class Scene3D {
  readonly renderer: THREE.WebGLRenderer;
  readonly scene = new THREE.Scene();
  readonly camera: THREE.PerspectiveCamera;
  readonly controls: OrbitControls;
  readonly robot: URDFRobot | null;
  private paths = new Map<string, Polyline>();
  private markers = new Map<string, THREE.Mesh>();
  private arrow: THREE.ArrowHelper;
  private raycaster = new THREE.Raycaster();
  /** The joint angles the arm was last drawn at, and the measured position of that state. */
  q: number[] | null = null;
  drawnAt: number[] | null = null;

  /** Throws when the browser has no WebGL (the caller shows why instead of the view). */
  constructor(
    readonly canvas: HTMLCanvasElement,
    opts: { arm: boolean },
  ) {
    // No multisampling and no preserved buffer: without a GPU (headless browsers, remote
    // desktops) WebGL runs on the CPU, where both cost more than the whole rest of the page.
    this.renderer = new THREE.WebGLRenderer({ canvas, antialias: false, preserveDrawingBuffer: false });
    this.renderer.setPixelRatio(1);
    this.renderer.setSize(canvas.width, canvas.height, false);
    this.scene.background = new THREE.Color(0xfafafa);
    this.camera = new THREE.PerspectiveCamera(40, canvas.width / canvas.height, 0.01, 50);
    this.camera.up.set(0, 0, 1);
    this.camera.position.set(1.9, 1.3, 1.2);
    this.controls = new OrbitControls(this.camera, canvas);
    this.controls.target.set(0.3, 0, 0.55);
    this.controls.enableDamping = false;
    this.controls.update();
    this.scene.add(new THREE.HemisphereLight(0xffffff, 0x666666, 1.4));
    const sun = new THREE.DirectionalLight(0xffffff, 1.2);
    sun.position.set(2, 1.5, 3);
    this.scene.add(sun);
    const grid = new THREE.GridHelper(2, 20, 0xbbbbbb, 0xe0e0e0);
    grid.rotation.x = Math.PI / 2; // into the x-y plane: z is up
    this.scene.add(grid);
    this.scene.add(new THREE.AxesHelper(0.2));
    if (opts.arm) {
      const loader = new URDFLoader();
      loader.parseCollision = false;
      this.robot = loader.parse(URDF);
      this.scene.add(this.robot);
    } else this.robot = null;
    this.arrow = new THREE.ArrowHelper(new THREE.Vector3(1, 0, 0), new THREE.Vector3(), 0.1, 0xd81b60);
    this.arrow.visible = false;
    this.scene.add(this.arrow);
  }

  /** Poses the arm at joint angles `q` (rad, the contract's order) of a state measured at `p`. */
  setArm(q: Vec | null, p: Vec | null = null) {
    if (!this.robot || !q) return;
    JOINTS.forEach((name, i) => this.robot!.setJointValue(name, q[i]));
    this.q = Array.from(q);
    this.drawnAt = p && Array.from(p);
  }

  /** Whether the force arrow is drawn. */
  forceShown(): boolean {
    return this.arrow.visible;
  }

  /** Draws (or replaces) the polyline `name` through `points`, every `stride`-th of them. */
  setPath(name: string, points: Vec[], color: number | string, stride = 1, opacity = 1) {
    let line = this.paths.get(name);
    if (!line) {
      line = new Polyline(color, opacity);
      this.paths.set(name, line);
      this.scene.add(line.line);
    }
    line.set(points, stride);
  }

  /** How many points each polyline has, by name (for the browser tests). */
  pathCounts(): Record<string, number> {
    return Object.fromEntries([...this.paths].map(([k, v]) => [k, v.count]));
  }

  /** Removes every polyline whose name starts with `prefix`. */
  clearPaths(prefix = "") {
    for (const [name, line] of this.paths)
      if (name.startsWith(prefix)) {
        this.scene.remove(line.line);
        line.dispose();
        this.paths.delete(name);
      }
  }

  /** A sphere of radius `r` at `p`, or hidden for `null`; `onTop` draws it over everything (a
   * handle the arm's own links must not hide). */
  setMarker(name: string, p: Vec | null, color: number, r = 0.015, opacity = 1, onTop = false) {
    let m = this.markers.get(name);
    if (!m) {
      m = new THREE.Mesh(
        new THREE.SphereGeometry(1, 20, 14),
        new THREE.MeshLambertMaterial({ transparent: opacity < 1, opacity, depthTest: !onTop }),
      );
      m.name = name;
      if (onTop) m.renderOrder = 10;
      this.markers.set(name, m);
      this.scene.add(m);
    }
    (m.material as THREE.MeshLambertMaterial).color.setHex(color);
    m.scale.setScalar(r);
    m.visible = p !== null;
    if (p) m.position.copy(v3(p));
  }

  /** The human force `f` (N) as an arrow at `at`, or hidden for `null` or a negligible force. */
  setForce(at: Vec | null, f: Vec | null) {
    const n = f ? Math.hypot(f[0], f[1], f[2]) : 0;
    this.arrow.visible = !!at && n > 0.5;
    if (!this.arrow.visible) return;
    this.arrow.position.copy(v3(at!));
    this.arrow.setDirection(v3(f!).divideScalar(n));
    const len = n * ARROW_M_PER_N;
    this.arrow.setLength(len, Math.min(0.05, 0.3 * len), Math.min(0.03, 0.2 * len));
  }

  /** The world matrix (column-major, 16 numbers) of each URDF link, for the browser tests. */
  linkMatrices(): Record<string, number[]> {
    if (!this.robot) return {};
    this.robot.updateMatrixWorld(true);
    return Object.fromEntries(LINKS.map((l) => [l, this.robot!.links[l].matrixWorld.toArray()]));
  }

  /** Whether the pointer at client position (x, y) is over the marker `name`. */
  hits(name: string, x: number, y: number): boolean {
    const m = this.markers.get(name);
    if (!m?.visible) return false;
    this.raycaster.setFromCamera(this.ndc(x, y), this.camera);
    return this.raycaster.intersectObject(m, false).length > 0;
  }

  /** Where the pointer ray at client position (x, y) meets the plane through `through` facing
   * the camera: the point a drag pulls towards. */
  onViewPlane(x: number, y: number, through: Vec): number[] | null {
    this.raycaster.setFromCamera(this.ndc(x, y), this.camera);
    const normal = this.camera.getWorldDirection(new THREE.Vector3());
    const plane = new THREE.Plane().setFromNormalAndCoplanarPoint(normal, v3(through));
    const hit = this.raycaster.ray.intersectPlane(plane, new THREE.Vector3());
    return hit ? [hit.x, hit.y, hit.z] : null;
  }

  /** The client position of world point `p` (for the browser tests' pointer). */
  toClient(p: Vec): [number, number] {
    const r = this.canvas.getBoundingClientRect();
    const s = v3(p).project(this.camera);
    return [r.left + ((s.x + 1) / 2) * r.width, r.top + ((1 - s.y) / 2) * r.height];
  }

  private ndc(x: number, y: number): THREE.Vector2 {
    const r = this.canvas.getBoundingClientRect();
    return new THREE.Vector2(((x - r.left) / r.width) * 2 - 1, -((y - r.top) / r.height) * 2 + 1);
  }

  render() {
    this.renderer.render(this.scene, this.camera);
  }

  dispose() {
    this.controls.dispose();
    this.clearPaths();
    this.renderer.dispose();
    // Give the context back now: a browser keeps only some 16 alive, and every visit to a view
    // makes one.
    this.renderer.forceContextLoss();
  }
}
