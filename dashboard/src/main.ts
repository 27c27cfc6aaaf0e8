/** The dashboard's entry: the tabs, the token, the robot list; the views are in views/. */

import "uplot/dist/uPlot.min.css";
import "./style.css";
import { signIn, signedIn } from "./api";
import { $, el } from "./dom";
import { refreshRobots, switchRobot } from "./robot";
import { register, show } from "./shell";
import { gainsView } from "./views/gains";
import { liveView } from "./views/live";
import { modelsView } from "./views/models";
import { runsView } from "./views/runs";

register({ live: liveView, gains: gainsView, models: modelsView, runs: runsView });

async function start() {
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
  const tokenButton = el("button", { id: "token" }, "sign in");
  const signInWith = async (t: string) => {
    try {
      await signIn(t);
      tokenButton.textContent = "signed in ✓";
    } catch (e) {
      tokenButton.textContent = "sign in";
      alert(`sign in: ${(e as Error).message}`);
    }
  };
  tokenButton.onclick = () => {
    const t = prompt("API token (printed by the server at its first start, stored in its data directory)");
    if (t) void signInWith(t);
  };
  tabs.append(tokenButton);
  // `phri up` prints the dashboard's address with the token in the fragment (`#token=`),
  // which the browser never sends to a server: it signs in with it once (a session cookie
  // stands for it from then on), and it is removed from the address and kept nowhere.
  const fragment = new URLSearchParams(location.hash.slice(1));
  const fromAddress = fragment.get("token");
  if (fromAddress) {
    history.replaceState(null, "", location.pathname + location.search);
    await signInWith(fromAddress);
  } else if (await signedIn()) {
    tokenButton.textContent = "signed in ✓";
  }
  ($("robot") as HTMLSelectElement).onchange = (e) => switchRobot((e.target as HTMLSelectElement).value);
  refreshRobots();
  window.setInterval(refreshRobots, 2000);
  show("live");
}

void start();
