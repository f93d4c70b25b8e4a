// Rigs and their status; instructors open or close a rig's queue.

import { api, type Rig } from "../api";
import type { Ctx } from "../main";
import { badge, fmtTime, h, showError, statusBox, table, handler } from "../ui";
import { loadRigs } from "./dashboard";

export async function rigsPage(root: HTMLElement, ctx: Ctx): Promise<void> {
  const staff = ctx.me.role !== "student";
  const box = h("div", {});
  const status = statusBox();
  let timer = 0;
  const refresh = async () => {
    if (left) return;
    try {
      const rigs = await loadRigs();
      // Never rebuild under a keyboard user's focus.
      if (box.contains(document.activeElement)) {
        timer = window.setTimeout(() => void refresh(), 5000);
        return;
      }
      box.replaceChildren(
        rigs.length
          ? table(
              ["Rig", "Backend", "Attached", "Status", "Waiting", "Running", "Slot now", "Open queue", ""],
              rigs.map((r) => [
                r.name,
                r.backend + (r.device ? ` (${r.device})` : ""),
                attachment(r),
                badge(r.status),
                String(r.queued),
                r.running_job ? h("a", { href: `#/jobs/${r.running_job}/live` }, `#${r.running_job}`) : "—",
                r.current_slot ? `${fmtTime(r.current_slot.start)} – ${fmtTime(r.current_slot.end)}${r.current_slot.booked_by ? `, ${r.current_slot.booked_by}` : ""}` : "—",
                staff ? openToggle(r) : r.open_queue ? "yes" : "only in booked slots",
                h("a", { href: `#/rigs/${encodeURIComponent(r.name)}/live` }, "Watch"),
              ]),
            )
          : h("p", {}, "No rigs."),
      );
    } catch (e) {
      showError(status, e);
    }
    timer = window.setTimeout(() => void refresh(), 5000);
  };
  const openToggle = (r: Rig) => {
    const cb = h("input", { type: "checkbox", checked: r.open_queue, id: `open-${r.name}` });
    cb.addEventListener("change", handler(async () => {
      try {
        await api("PATCH", `/api/rigs/${encodeURIComponent(r.name)}`, { open_queue: cb.checked });
      } catch (e) {
        cb.checked = !cb.checked;
        showError(status, e);
      }
    }));
    const text = document.createTextNode(cb.checked ? "open" : "slots only");
    cb.addEventListener("change", () => (text.data = cb.checked ? "open" : "slots only"));
    return h("label", { for: cb.id, class: "radio" }, cb, text);
  };
  let left = false;
  ctx.onLeave(() => {
    left = true;
    clearTimeout(timer);
  });
  root.append(h("h1", {}, "Rigs"), box, status);
  await refresh();
}

/** Where a rig is attached: here, or a rig agent with its link's state, address,
 * round-trip time and last heartbeat. */
function attachment(r: Rig): HTMLElement | string {
  const link = r.link;
  if (r.attached !== "agent" || !link) return "here";
  const parts: string[] = [];
  if (link.peer) parts.push(`from ${link.peer}`);
  if (link.rtt_ms != null) parts.push(`round trip ${link.rtt_ms.toFixed(1)} ms`);
  if (link.last_heartbeat_age_s != null) parts.push(`heartbeat ${link.last_heartbeat_age_s.toFixed(0)} s ago`);
  else if (link.last_heartbeat_at) parts.push(`last heartbeat ${fmtTime(link.last_heartbeat_at)}`);
  if (link.state !== "connected" && link.disconnected_at) parts.push(`since ${fmtTime(link.disconnected_at)}`);
  if (link.last_error) parts.push(link.last_error);
  return h("span", { class: "attachment" }, "agent ", badge(link.state), parts.length ? ` ${parts.join(", ")}` : "");
}
