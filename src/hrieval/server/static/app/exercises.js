// The exercises and the gestures on the green target circle that complete one repetition.
//
// Every completed repetition is reported to the robot as std_msgs/Bool {data: true} on
// /huro_app_circle, as the paper's app does on a touch of the target (docs/topics.md).

export const EXERCISES = [
  {
    id: "touch",
    title: "Touch the circle",
    summary: "Reach the phone on the robot and touch the green circle.",
    how: "Reach out and touch the green circle. The robot then moves the phone to a new place.",
    label: "Touch",
    icon: "●",
  },
  {
    id: "hold",
    title: "Touch and hold",
    summary: "Keep your hand on the circle until the ring is full (2 s).",
    how: "Touch the circle and keep your finger on it until the dark ring closes.",
    label: "Hold",
    icon: "◐",
    holdMs: 2000,
  },
  {
    id: "swipe",
    title: "Swipe left and right",
    summary: "Slide the circle to the side, alternating left and right.",
    how: "Put your finger on the circle and slide it to the side shown.",
    label: "Swipe",
    icon: "⇆",
  },
];

export function exerciseById(id) {
  return EXERCISES.find((e) => e.id === id);
}

const LOCK_MS = 800; // ignore taps right after a repetition (a bounce is not a second reach)
const SWIPE_PX = 90;

/**
 * Listen for the gesture of `exercise` on the `target` button; `onRep()` for each completed repetition,
 * `onFeedback(text)` for guidance. Returns a function that removes the listeners.
 */
export function attachGesture(target, label, exercise, { onRep, onFeedback }) {
  let lockedUntil = 0;
  let holdTimer = null;
  let swipe = null;
  let direction = -1; // swipe: -1 left, +1 right
  const listeners = [];
  const on = (type, fn) => {
    target.addEventListener(type, fn);
    listeners.push([type, fn]);
  };
  const setLabel = () => {
    label.textContent = exercise.id === "swipe" ? (direction < 0 ? "← Swipe left" : "Swipe right →") : exercise.label;
  };
  const done = () => {
    lockedUntil = performance.now() + LOCK_MS;
    target.classList.remove("done");
    void target.offsetWidth; // restart the animation
    target.classList.add("done");
    onRep();
  };
  const locked = () => performance.now() < lockedUntil;

  target.style.setProperty("--hold-ms", `${exercise.holdMs || 2000}ms`);
  target.classList.toggle("hold-mode", exercise.id === "hold");
  setLabel();

  if (exercise.id === "touch") {
    on("pointerdown", (ev) => {
      ev.preventDefault();
      if (!locked()) done();
    });
    on("click", (ev) => {
      // keyboard (Enter / Space) and assistive technology: a click without a pointer down
      if (ev.detail === 0 && !locked()) done();
    });
  } else if (exercise.id === "hold") {
    const cancel = (message) => {
      if (holdTimer === null) return;
      clearTimeout(holdTimer);
      holdTimer = null;
      target.classList.remove("holding");
      if (message) onFeedback(message);
    };
    on("pointerdown", (ev) => {
      ev.preventDefault();
      if (locked() || holdTimer !== null) return;
      target.setPointerCapture?.(ev.pointerId);
      target.classList.add("holding");
      onFeedback("Keep holding…");
      holdTimer = setTimeout(() => {
        holdTimer = null;
        target.classList.remove("holding");
        done();
      }, exercise.holdMs);
    });
    for (const type of ["pointerup", "pointercancel"]) on(type, () => cancel("Hold a little longer."));
  } else if (exercise.id === "swipe") {
    on("pointerdown", (ev) => {
      ev.preventDefault();
      if (locked()) return;
      target.setPointerCapture?.(ev.pointerId);
      swipe = { x0: ev.clientX, dx: 0 };
      target.style.transition = "none";
    });
    on("pointermove", (ev) => {
      if (!swipe) return;
      swipe.dx = ev.clientX - swipe.x0;
      target.style.transform = `translateX(${swipe.dx}px)`;
    });
    const end = () => {
      if (!swipe) return;
      const { dx } = swipe;
      swipe = null;
      target.style.transition = "";
      target.style.transform = "";
      if (Math.sign(dx) === direction && Math.abs(dx) >= SWIPE_PX) {
        direction = -direction;
        setLabel();
        done();
      } else if (Math.abs(dx) > 10) {
        onFeedback(direction < 0 ? "Slide further to the left." : "Slide further to the right.");
      }
    };
    on("pointerup", end);
    on("pointercancel", end);
  }

  return () => {
    clearTimeout(holdTimer);
    for (const [type, fn] of listeners) target.removeEventListener(type, fn);
    target.classList.remove("holding", "done", "hold-mode");
    target.style.transform = "";
  };
}
