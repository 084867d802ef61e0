"""The dashboard in headless Chromium (issue 15): the paper's example injected through the page, remote markup
shown as text, the live syntax check's column, and the read-only page.

Skips cleanly where chromium, chromedriver or selenium is missing (``dashboard_util.chrome``).  Robots are
real ``taskupdate robot`` processes over DDS on loopback, on the test's own ``ROS_DOMAIN_ID``
(dds_domain.py), signed with the session keystore of conftest.py; waits are generous (shared machine).
"""

from __future__ import annotations

import os
import time

from helpers.dashboard_util import PAPER, browser_module, dashboard, open_live, paper_robots, type_formulas, wait_for

pytestmark, env, driver = browser_module()

from selenium.webdriver.common.by import By  # noqa: E402

from taskupdate_ros.security.keys import write_keystore  # noqa: E402

ROWS_JS = """return [...document.querySelectorAll('#robots tbody tr')].map(tr => {
  const td = [...tr.children].map(c => c.textContent);
  return [tr.getAttribute('data-robot'), {status: tr.querySelector('.status').textContent, region: td[2], step: td[3],
          task: td[4], assigned: td[5], satisfied: td[6], prefix: td[7],
          sequencer: tr.querySelector('.badge.sequencer') !== null}];
});"""


def rows(driver) -> dict[str, dict[str, str]]:
    """The robots table: robot id -> {status, region, prefix, ...}, read in one script (the page redraws it)."""
    return dict(driver.execute_script(ROWS_JS))


def texts(driver, css: str) -> list[str]:
    return driver.execute_script("return [...document.querySelectorAll(arguments[0])].map(e => e.textContent)", css)


def test_paper_example_injected_from_the_page(env, tmp_path, driver):
    """Three robot processes; the paper's task typed into the form and submitted as the operator: the page shows
    alpha [robot1, robot1, robot2], every robot's plan as SVG paths in its colour and the prefix-complete state."""
    with paper_robots(env, tmp_path, 0.2) as sc, dashboard([str(PAPER), "--transport", "dds"], env) as url:
        ids = sc.robot_ids
        open_live(driver, url)
        # the paper's timing: every robot executed after_steps steps and holds
        wait_for(driver, lambda d: all(rows(d).get(r, {}).get("status") == "waiting" for r in ids), 120,
                 "three waiting robots")
        submit = type_formulas(driver, sc.new_task.subtasks)
        assert len(driver.find_elements(By.CSS_SELECTOR, "#inject-check .check-ok")) == 3
        submit.click()
        alpha = wait_for(driver, lambda d: texts(d, "#inject-result .injection.inj-allocated .alpha-value"), 120,
                         "the allocation")
        assert alpha[0] == "[robot1, robot1, robot2]"
        assert texts(driver, "#allocations .allocation .alpha-value")[0] == "[robot1, robot1, robot2]"
        wait_for(driver, lambda d: all(rows(d)[r]["prefix"] == "complete" and rows(d)[r]["status"] == "cycling"
                                       for r in ids), 120, "every robot's prefix complete")
        table = rows(driver)
        assert table["robot1"]["satisfied"] == "[0, 1]" and table["robot2"]["satisfied"] == "[2]"
        assert sum(table[r]["sequencer"] for r in ids) == 1  # the heartbeats name one sequencer
        strokes = driver.execute_script("""const out = {};
          for (const p of document.querySelectorAll('#plans path')) {
            (out[p.getAttribute('data-robot')] ||= []).push(p.getAttribute('stroke')); }
          return out;""")
        for r in ids:  # each robot's plan is drawn, in its own colour
            assert strokes.get(r), f"no plan path for {r}: {strokes}"
            assert len(set(strokes[r])) == 1
        assert len({strokes[r][0] for r in ids}) == 3
        kinds = set(texts(driver, "#events .ev-kind"))
        assert {"allocation_published", "prefix_complete"} <= kinds
        # the event stream is filterable by level and by text
        visible = """return [...document.querySelectorAll('#events li.event')].filter(li => !li.hidden)
                       .map(li => [li.getAttribute('data-level'), li.textContent]);"""
        assert any(level == "info" for level, _ in driver.execute_script(visible))
        driver.find_element(By.CSS_SELECTOR, '#event-filters input[value="info"]').click()
        assert all(level != "info" for level, _ in driver.execute_script(visible))
        driver.find_element(By.CSS_SELECTOR, '#event-filters input[value="info"]').click()
        driver.find_element(By.ID, "event-text").send_keys("prefix_complete")
        shown = driver.execute_script(visible)
        assert shown and all("prefix_complete" in text for _, text in shown)
        driver.find_element(By.ID, "event-text").clear()
        driver.execute_script("document.getElementById('event-text').dispatchEvent(new Event('input'))")
        shot = os.environ.get("DASHBOARD_SCREENSHOT")
        if shot:  # docs/results/dashboard.png is taken this way
            time.sleep(1.0)
            driver.save_screenshot(shot)


EVIL_REGION = '<script>window.__pwned=1</script><b id="x">bold</b>'
EVIL_MESSAGE = '<img src=x onerror="window.__pwned=2"><script>window.__pwned=3</script> & <i>markup</i>'


def test_remote_markup_is_shown_as_text(env, driver, session_keystore):
    """A signed robot_state whose region, and an event whose message, hold a script and markup: the page shows
    them verbatim as text and creates no element from them.  Then the robot falls silent (shown lost at once)
    and comes back (shown rejoined)."""
    from taskupdate_ros.nodes import messages
    from taskupdate_ros.security import load_security
    from taskupdate_ros.transport.dds import DdsTransport

    sec = load_security(member="robot1", keys_dir=session_keystore)
    with dashboard([str(PAPER), "--transport", "dds", "--lost-after", "2"], env) as url:
        t = DdsTransport("test_dashboard_evil", domain_id=int(env["ROS_DOMAIN_ID"]))
        try:
            codec = messages.Codec(sec, t.now)
            t.advertise("/taskupdate/robot_state")
            t.advertise("/taskupdate/events")
            open_live(driver, url)

            def send() -> None:
                st = messages.make("robot_state", "robot1", t.now(), robot="robot1", status="executing", step=3,
                                   region=EVIL_REGION, plan={"prefix": [EVIL_REGION, "room1"], "cycle": ["room1"]})
                t.publish("/taskupdate/robot_state", codec.encode("robot_state", st))
                ev = messages.make("event", "robot1", t.now(), level="warning", kind="error", message=EVIL_MESSAGE)
                t.publish("/taskupdate/events", codec.encode("event", ev))

            def shown(d) -> bool:
                send()
                t.spin(timeout=0.3)
                return (rows(d).get("robot1", {}).get("region") == EVIL_REGION
                        and EVIL_MESSAGE in texts(d, "#events .ev-msg"))

            wait_for(driver, shown, 90, "the hostile robot_state and event")
            assert driver.execute_script("return window.__pwned === undefined")
            assert driver.execute_script("return document.scripts.length") == 1  # app.js only
            assert driver.find_elements(By.CSS_SELECTOR, "b, i, img, #x") == []
            labels = texts(driver, "#map .region-label")
            assert EVIL_REGION in labels  # a region the scenario does not know, drawn as text on the map
            page = driver.find_element(By.TAG_NAME, "body").text
            assert EVIL_REGION in page and EVIL_MESSAGE in page
            # silent for longer than --lost-after: shown lost at once (row, map, alert); back: rejoined
            wait_for(driver, lambda d: rows(d)["robot1"]["status"] == "lost", 30, "robot1 shown lost")
            assert "robot1 lost" in texts(driver, "#alerts .alert-lost")
            assert texts(driver, '#robot-marks g.robot.st-lost[data-robot="robot1"] .lost-label') == ["lost"]

            def back(d) -> bool:
                send()
                t.spin(timeout=0.3)
                return rows(d)["robot1"]["status"] == "executing"

            wait_for(driver, back, 30, "robot1 back")
            assert "robot1 rejoined" in texts(driver, "#alerts .alert-rejoined")
            assert texts(driver, '#robots tr[data-robot="robot1"] .badge.rejoined') == ["rejoined"]
            assert driver.execute_script("return window.__pwned === undefined")
        finally:
            t.shutdown()


def test_syntax_error_shows_its_column(env, driver):
    """The live check uses the server's parser: the column of the error, and unknown propositions."""
    with dashboard([str(PAPER), "--transport", "local"], env) as url:
        open_live(driver, url)
        box = driver.find_element(By.ID, "inject-formulas")
        box.send_keys("F(room1 & )\nF(kitchen)\nF(room3 & pull_lever)")
        errors = wait_for(driver, lambda d: texts(d, "#inject-check .check-error"), 30, "the check")
        assert len(errors) == 2
        assert "column 11" in errors[0] and "expected a formula" in errors[0]
        assert "'kitchen'" in errors[1]
        assert len(driver.find_elements(By.CSS_SELECTOR, "#inject-check .check-ok")) == 1
        assert not driver.find_element(By.ID, "inject-submit").is_enabled()  # nothing wrong can be sent
        caret = texts(driver, "#inject-check pre.caret")[0].splitlines()
        assert caret[1].index("^") == 10  # under column 11


def test_read_only_page_has_no_submit(env, driver, tmp_path):
    """A keystore without an operator key: the page says it is read-only and has no submit control."""
    keys = tmp_path / "keys"
    write_keystore(str(keys), ["robot1", "robot2", "robot3"], [])
    e = dict(env, TASKUPDATE_KEYS=str(keys))
    with dashboard([str(PAPER), "--transport", "local"], e) as url:
        open_live(driver, url)
        note = wait_for(driver, lambda d: (n := d.find_element(By.ID, "readonly-note")).is_displayed() and n, 30,
                        "the read-only note")
        assert "read-only" in note.text and "no operator key" in note.text
        assert driver.find_elements(By.ID, "inject-submit") == []
        assert driver.find_elements(By.CSS_SELECTOR, "button") == []
        assert driver.find_element(By.ID, "mode-badge").text == "read-only"
