/** The dashboard's entry: the tabs, the token, the robot list; the views are in views/. */

import "uplot/dist/uPlot.min.css";
import "./style.css";
import { setToken, token } from "./api";
import { $, el } from "./dom";
import { refreshRobots, switchRobot } from "./robot";
import { register, show } from "./shell";
import { gainsView } from "./views/gains";
import { liveView } from "./views/live";
import { modelsView } from "./views/models";
import { runsView } from "./views/runs";

register({ live: liveView, gains: gainsView, models: modelsView, runs: runsView });

function start() {
  const tabs = $("tabs");
  for (const [name, label] of [
    ["live", "Live"],
    ["gains", "Gains"],
    ["models", "Demonstrations & models"],
    ["runs", "Runs"],
  ]) {
    const b = el("button", { "data-view": name }, label);
    b.onclick = () => show(name);
    tabs.append(b);
  }
  const tokenButton = el("button", { id: "token" }, token() ? "token ✓" : "set token");
  tokenButton.onclick = () => {
    const t = prompt(
      "API token (printed by the server at its first start, stored in its data directory)",
      token(),
    );
    if (t !== null) {
      setToken(t);
      tokenButton.textContent = t ? "token ✓" : "set token";
    }
  };
  tabs.append(tokenButton);
  // `phri up` prints the dashboard's address with the token in the fragment (`#token=`),
  // which the browser never sends to a server; it is taken and removed from the address.
  const fragment = new URLSearchParams(location.hash.slice(1));
  if (fragment.get("token")) {
    setToken(fragment.get("token")!);
    tokenButton.textContent = "token ✓";
    history.replaceState(null, "", location.pathname + location.search);
  }
  ($("robot") as HTMLSelectElement).onchange = (e) => switchRobot((e.target as HTMLSelectElement).value);
  refreshRobots();
  window.setInterval(refreshRobots, 2000);
  show("live");
}

start();
