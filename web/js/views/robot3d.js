// The robot in 3D, from the URDF's links and joints (`GET /api/robot`'s
// `tree`), drawn with simple shapes: a rod from each link's frame to every
// joint it carries, a ball at each moving joint. It shows the reference pose,
// the pending command (animated and scrubbable, with the predicted tool path
// over the reference) and, during a trial, the measured joints. Joints
// within NEAR_LIMIT of a limit turn red.

import * as THREE from "../../vendor/three/three.module.js";

const COLORS = { link: 0x8a94a6, joint: 0x0072b2, near: 0xd62728, tool: 0xe69f00, reference: 0x111111, predicted: 0x0072b2 };

export class RobotView {
  constructor(canvas) {
    this.canvas = canvas;
    this.renderer = new THREE.WebGLRenderer({ canvas, antialias: true, preserveDrawingBuffer: true });
    this.renderer.setPixelRatio(1);
    this.renderer.setSize(canvas.width, canvas.height, false);
    this.scene = new THREE.Scene();
    this.scene.background = new THREE.Color(0xf7f8fa);
    this.camera = new THREE.PerspectiveCamera(40, canvas.width / canvas.height, 0.01, 50);
    this.scene.add(new THREE.HemisphereLight(0xffffff, 0x667788, 2.2));
    const sun = new THREE.DirectionalLight(0xffffff, 1.5);
    sun.position.set(2, 3, 4);
    this.scene.add(sun);
    // URDF is z-up; three.js is y-up.
    this.world = new THREE.Group();
    this.world.rotation.x = -Math.PI / 2;
    this.scene.add(this.world);
    const grid = new THREE.GridHelper(2, 10, 0xb0b6c0, 0xd8dce2);
    grid.rotation.x = Math.PI / 2;
    this.world.add(grid);
    this.joints = [];
    this.paths = new THREE.Group();
    this.world.add(this.paths);
    this.azimuth = 0.9;
    this.dragging = null;
    this.frame = null; // the pending animation frame, if a draw is queued
    canvas.addEventListener("pointerdown", (e) => { this.dragging = e.clientX; canvas.setPointerCapture(e.pointerId); });
    canvas.addEventListener("pointermove", (e) => {
      if (this.dragging === null) return;
      this.azimuth += (e.clientX - this.dragging) * 0.01;
      this.dragging = e.clientX;
      this.aim();
      this.render();
    });
    canvas.addEventListener("pointerup", () => { this.dragging = null; });
  }

  // `robot`: the body of GET /api/robot.
  setRobot(robot) {
    this.robot = robot;
    const links = new Map([[robot.root_link, this.world]]);
    const material = (color) => new THREE.MeshStandardMaterial({ color, roughness: 0.6, metalness: 0.1 });
    for (const j of robot.tree) {
      const parent = links.get(j.parent) || this.world;
      const origin = new THREE.Group();
      origin.position.fromArray(j.origin.xyz);
      origin.quaternion.fromArray(j.origin.quat_xyzw);
      parent.add(origin);
      const rod = new THREE.Vector3().fromArray(j.origin.xyz);
      const length = rod.length();
      if (length > 1e-4) {
        const mesh = new THREE.Mesh(new THREE.CylinderGeometry(0.018, 0.018, length, 12), material(COLORS.link));
        mesh.position.copy(rod).multiplyScalar(0.5);
        mesh.quaternion.setFromUnitVectors(new THREE.Vector3(0, 1, 0), rod.clone().normalize());
        parent.add(mesh);
      }
      const motion = new THREE.Group();
      origin.add(motion);
      links.set(j.child, motion);
      let ball = null;
      if (j.motion !== "fixed") {
        ball = new THREE.Mesh(new THREE.SphereGeometry(0.03, 16, 12), material(COLORS.joint));
        origin.add(ball);
      }
      const limits = j.controlled == null ? null : robot.joints[j.controlled];
      this.joints.push({ spec: j, motion, ball, axis: new THREE.Vector3().fromArray(j.axis), limits });
    }
    // The tool: a short orange rod from the end-effector link to the tool frame.
    const ee = links.get(robot.end_effector_link);
    if (ee) {
      const tip = new THREE.Vector3().fromArray(robot.tool.xyz);
      const mesh = new THREE.Mesh(new THREE.CylinderGeometry(0.008, 0.008, Math.max(tip.length(), 1e-3), 8), material(COLORS.tool));
      mesh.position.copy(tip).multiplyScalar(0.5);
      if (tip.length() > 1e-6) mesh.quaternion.setFromUnitVectors(new THREE.Vector3(0, 1, 0), tip.clone().normalize());
      ee.add(mesh);
      this.tool = new THREE.Object3D();
      this.tool.position.copy(tip);
      ee.add(this.tool);
    }
    this.canvas.dataset.links = String(links.size);
    this.canvas.dataset.joints = String(this.joints.filter((j) => j.ball).length);
    this.showReference();
    this.aim();
    this.render();
  }

  // The reference pose: every controlled joint at its configured reference.
  showReference() {
    this.pose(this.robot.joints.map((j) => j.reference), "reference");
  }

  // Poses the robot at the controlled joints `q` (command order); `source`
  // says what the picture is (reference, command, measured) for the page.
  pose(q, source) {
    let near = 0;
    for (const j of this.joints) {
      const value = j.spec.controlled == null ? j.spec.reference : q[j.spec.controlled];
      if (j.spec.motion === "revolute") j.motion.quaternion.setFromAxisAngle(j.axis, value);
      else if (j.spec.motion === "prismatic") j.motion.position.copy(j.axis).multiplyScalar(value);
      // `near_limit_margin` is the server's definition of near (GET /api/robot).
      if (j.ball && j.limits && j.limits.near_limit_margin != null) {
        const margin = Math.min(value - j.limits.lower, j.limits.upper - value);
        const isNear = margin < j.limits.near_limit_margin;
        j.ball.material.color.setHex(isNear ? COLORS.near : COLORS.joint);
        if (isNear) near++;
      }
    }
    this.canvas.dataset.source = source;
    this.canvas.dataset.nearLimit = String(near);
    this.render();
    if (this.tool) {
      const p = new THREE.Vector3();
      this.tool.getWorldPosition(p);
      // In the URDF frame (undo the z-up turn) for tests and the caption.
      this.canvas.dataset.tool = [p.x, -p.z, p.y].map((v) => v.toFixed(4)).join(",");
    }
  }

  // Tool paths [x, y, z] (m, base frame): the reference and the predicted one.
  setPaths(reference, predicted) {
    this.paths.clear();
    const line = (pts, color, dashed) => {
      const geometry = new THREE.BufferGeometry().setFromPoints(pts.map((p) => new THREE.Vector3(p[0], p[1], p[2])));
      const mat = dashed ? new THREE.LineDashedMaterial({ color, dashSize: 0.01, gapSize: 0.006 }) : new THREE.LineBasicMaterial({ color });
      const l = new THREE.Line(geometry, mat);
      if (dashed) l.computeLineDistances();
      this.paths.add(l);
    };
    if (reference && reference.length) line(reference, COLORS.reference, false);
    if (predicted && predicted.length) line(predicted, COLORS.predicted, true);
    this.aim();
    this.render();
  }

  // Frames what moves: the controlled joints and the paths (the camera
  // circles their bounding box); a fixed base below them may leave the view.
  aim() {
    const box = new THREE.Box3();
    const p = new THREE.Vector3();
    this.world.updateMatrixWorld(true);
    for (const j of this.joints) if (j.spec.controlled != null) box.expandByPoint(j.motion.getWorldPosition(p));
    if (this.tool) box.expandByPoint(this.tool.getWorldPosition(p));
    box.expandByObject(this.paths);
    if (box.isEmpty()) box.setFromCenterAndSize(new THREE.Vector3(0, 1, 0), new THREE.Vector3(1, 1, 1));
    const target = box.getCenter(new THREE.Vector3());
    const size = box.getSize(new THREE.Vector3()).length();
    // Far enough that the whole box fits the 40° field of view from above.
    const r = Math.max(0.8, 1.6 * size);
    this.camera.position.set(target.x + r * Math.sin(this.azimuth), target.y + 0.3 * r, target.z + r * Math.cos(this.azimuth));
    this.camera.lookAt(target);
  }

  // At most one draw per animation frame, however fast poses arrive: a
  // software-rendered draw takes tens of ms, and live samples must not queue
  // behind it (a busy page stops reading the WebSocket).
  render() {
    if (this.frame) return;
    this.frame = requestAnimationFrame(() => {
      this.frame = null;
      this.renderer.render(this.scene, this.camera);
      this.canvas.dataset.frames = String(Number(this.canvas.dataset.frames || 0) + 1);
    });
  }
}

// The pending command, played on the robot: a slider scrubs through the
// samples and Play animates them at the trial's own pace.
export class CommandPlayer {
  constructor(view, slider, button, caption) {
    Object.assign(this, { view, slider, button, caption, preview: null, timer: null });
    slider.oninput = () => { this.stop(); this.show(Number(slider.value)); };
    button.onclick = () => (this.timer ? this.stop() : this.play());
  }

  load(preview) {
    this.stop();
    this.preview = preview;
    this.slider.max = String(Math.max(0, preview.joint_path.length - 1));
    this.slider.value = "0";
    this.slider.disabled = false;
    this.button.disabled = false;
    this.view.setPaths(preview.reference_path, preview.predicted_path);
    this.show(0);
  }

  clear() {
    this.stop();
    this.preview = null;
    this.slider.disabled = true;
    this.button.disabled = true;
    this.view.setPaths([], []);
  }

  show(k) {
    const p = this.preview;
    if (!p) return;
    this.view.pose(p.joint_path[k], "command");
    this.view.canvas.dataset.sample = String(k * p.stride);
    this.caption.textContent = `trial ${p.trial} command, t = ${(k * p.stride * p.sample_period_s).toFixed(2)} s of ${(p.samples * p.sample_period_s).toFixed(1)} s`;
  }

  play() {
    const p = this.preview;
    if (!p) return;
    this.button.textContent = "Pause";
    const step = p.stride * p.sample_period_s * 1000;
    let last = performance.now();
    const tick = (now) => {
      if (!this.timer) return;
      if (now - last >= step) {
        last = now;
        const k = (Number(this.slider.value) + 1) % (p.joint_path.length || 1);
        this.slider.value = String(k);
        this.show(k);
      }
      this.timer = requestAnimationFrame(tick);
    };
    this.timer = requestAnimationFrame(tick);
  }

  stop() {
    if (this.timer) cancelAnimationFrame(this.timer);
    this.timer = null;
    this.button.textContent = "Play";
  }

  get playing() { return this.timer !== null; }
}
